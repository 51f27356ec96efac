"""scripts/bench_vs_voxelyze.py: both presets on the same bodies, VX1 beside them if built."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "bench_vs_voxelyze.py"
VX1 = os.environ.get("TORCHSOFT_VX1") or shutil.which("voxelyze")


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)


def test_without_vx1_it_prints_both_presets_alone():
    proc = run("--cases", "5x2,legged3x2", "--repeats", "1", "--vx1", "/nonexistent/voxelyze")
    assert proc.returncode == 0, proc.stderr
    assert "torchsoft's figures only" in proc.stderr
    out = json.loads(proc.stdout)
    assert out["machine"]["cpu"]
    assert [c["case"] for c in out["cases"]] == ["5x2", "legged3x2"]
    for case in out["cases"]:
        assert case["B"] == 2 and "ratio_vs_vx1" not in case
        assert case["vx1"]["evaluations_per_s"] > 0 and case["vx2"]["evaluations_per_s"] > 0
        # VX1's step has no E_hat: 1.57x the Voxelyze library's at nu = 0.35
        assert 1.5 < case["vx1"]["dt_s"] / case["vx2"]["dt_s"] < 1.6


def test_a_bad_case_is_an_error_naming_the_field():
    proc = run("--cases", "5by3")
    assert proc.returncode == 2 and proc.stderr.startswith("error: cases:")


@pytest.mark.skipif(not VX1, reason="set TORCHSOFT_VX1 to the paper-era voxelyze binary")
def test_with_vx1_it_times_the_same_bodies_and_gives_the_ratio():
    proc = run("--vx1", VX1, "--cases", "5x4", "--vx1-robots", "2", "--repeats", "3")
    assert proc.returncode == 0, proc.stderr
    case = json.loads(proc.stdout)["cases"][0]
    assert case["vx1_binary"]["robots"] == 2
    # VX1 ran once after each of the default preset's repeats; the ratio is the repeats'
    # median, each repeat's torchsoft evaluations/s over the VX1 run beside it
    ours, theirs = case["vx1"]["wall_s"], case["vx1_binary"]["wall_s"]
    assert len(ours) == len(theirs) == len(case["ratios_vs_vx1"]) == 3
    for ratio, a, b in zip(case["ratios_vs_vx1"], ours, theirs, strict=True):
        assert abs(ratio - (4 / a) / (2 / b)) < 0.01 * ratio + 0.01
    assert case["ratio_vs_vx1"] == sorted(case["ratios_vs_vx1"])[1]
