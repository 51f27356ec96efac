"""scripts/bench.py prints the figures the README and the issues quote, as JSON."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench.py"


@pytest.mark.parametrize("model", ["beam", "lattice"])
def test_bench_prints_consistent_json(model):
    out = subprocess.run([sys.executable, str(SCRIPT), "--steps", "50", "--no-genome",
                          "--threads", "1", "--cases", "3x4", "--repeats", "1", "--model", model],
                         capture_output=True, text=True, check=True).stdout
    report = json.loads(out)
    assert report["settings"]["model"] == model
    assert report["settings"]["ran"] in ("native", "eager")
    (case,) = report["physics"]
    assert (case["R"], case["B"], case["diverged"]) == (3, 4, 0)
    assert case["evaluations_per_s"] > 0 and case["node_steps_per_s"] > 0
    # A full evaluation lasts the settle plus 20 cycles at 5-10 Hz: 2.5-4.5 s of steps.
    assert 2.5 <= case["steps_per_evaluation"] * case["dt_s"] <= 4.5 + 1e-3
