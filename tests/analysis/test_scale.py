"""Paper scale: 90 trials x 5000 generations x 50 rows = 22.5 M rows, analysed end to end.

Slow (about a minute to write the data, and the analysis itself); run with

    .venv/bin/python -m pytest tests/analysis/test_scale.py -m slow -s

It prints the analysis wall and CPU time and peak resident memory of the analyze.py
process (on a loaded machine the wall time can exceed the limit while the CPU time does not).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .synthetic import simulate_history, write_run_json

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_paper_scale_history_is_analysed_in_two_minutes(tmp_path):
    multi = tmp_path / "multirun"
    t0 = time.perf_counter()
    for i, protection in enumerate(("none", "morph", "control")):
        d = multi / str(i)
        seeds = tuple(range(1, 31))
        write_run_json(d, protection, seeds, threshold=0.0)
        simulate_history(d / "history.parquet", seeds=seeds, generations=5000, population=25,
                         protection=protection, rng_seed=i)
    written = time.perf_counter() - t0
    size = sum(p.stat().st_size for p in multi.rglob("*.parquet"))
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "analyze.py"), str(multi),
         "--out", str(tmp_path / "out"), "--generations", "1000", "-1"],
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout's torchsoft
        capture_output=True, text=True, timeout=600,
    )
    elapsed = time.perf_counter() - t0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    peak_mb, cpu = usage.ru_maxrss / 1024, usage.ru_utime + usage.ru_stime
    assert proc.returncode == 0, proc.stderr
    print(f"\nwrote 22.5 M rows ({size / 2**20:.0f} MiB) in {written:.0f} s; "
          f"analyze.py took {elapsed:.1f} s ({cpu:.1f} s CPU), peak RSS {peak_mb:.0f} MiB")
    print(proc.stdout[-3000:])
    assert elapsed < 120
    assert peak_mb < 4096
