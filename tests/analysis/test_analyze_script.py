"""End to end: scripts/analyze.py on a tiny multirun writes every table and figure."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

from .synthetic import simulate_history, write_champions, write_run_json

ROOT = Path(__file__).resolve().parents[2]


def make_multirun(root: Path) -> Path:
    multi = root / "multirun"
    # morph: run.json, one history file, champions
    d = multi / "0"
    write_run_json(d, "morph", [1, 2, 3, 4], threshold=0.2)
    write_champions(d, simulate_history(d / "history.parquet", seeds=(1, 2, 3, 4),
                                        generations=12, population=5, rng_seed=1))
    # none: only a Hydra config with nested groups, history as a directory of parts
    d = multi / "1"
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text(
        "protection:\n  name: none\nthreshold: 0.2\nresolution: low\n")
    (d / "history.parquet").mkdir()
    write_champions(d, simulate_history(d / "history.parquet" / "part-0.parquet",
                                        seeds=(1, 2, 3, 4), generations=12, population=5,
                                        protection="none", rng_seed=2))
    # control: one treatment split over two run directories
    for i, seeds in ((2, (1, 2)), (3, (3, 4))):
        d = multi / str(i)
        write_run_json(d, "control", seeds)
        write_champions(d, simulate_history(d / "history.parquet", seeds=seeds,
                                            generations=12, population=5, rng_seed=i))
    return multi


def test_analyze_writes_every_output(tmp_path):
    multi = make_multirun(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "analyze.py"), str(multi), "--out", str(out),
         "--generations", "5", "-1", "--within", "2", "-1", "--resamples", "200",
         "--waterfall-trial", "2", "--top", "3", "--ci-points", "5"],
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout's torchsoft
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    treatments = ["control_R5", "morph_t0.2_R5", "none_R5"]
    expected = ["results.md", "results.csv", "pvalues.csv", "best_fitness.csv", "fitness.png"]
    expected += [f"waterfall_{t}.png" for t in treatments]
    expected += [f"morphologies_{t}.png" for t in treatments]
    for name in expected:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    with open(out / "results.csv") as f:
        results = list(csv.DictReader(f))
    assert [r["treatment"] for r in results] == ["control R=5", "morph t=0.2 R=5", "none R=5"]
    assert all(r["trials"] == "4" and r["generation"] == "11" for r in results)
    with open(out / "pvalues.csv") as f:
        pvalues = list(csv.DictReader(f))
    assert len(pvalues) == 3 * 2 + 3  # pairs at two generations, and one within each
    with open(out / "best_fitness.csv") as f:
        assert sum(1 for _ in csv.DictReader(f)) == 3 * 12
    md = (out / "results.md").read_text()
    assert "| morph t=0.2 R=5 | 4 |" in md and "Within a treatment" in md
    assert "| morphological overtakes | controller overtakes |" in md
