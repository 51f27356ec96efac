"""Torch threads follow the CPUs a job is given: SLURM_CPUS_PER_TASK inside a SLURM job
(whose affinity, without CPU binding, is the whole node), else the affinity (issue 36)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from torchsoft.threads import allowed_cpus

ROOT = Path(__file__).resolve().parents[1]


def test_slurm_cpus_per_task_wins_over_the_affinity(monkeypatch):
    monkeypatch.setenv("SLURM_CPUS_PER_TASK", "7")
    assert allowed_cpus() == 7


@pytest.mark.parametrize("value", [None, "", "0", "two"])
def test_without_a_usable_slurm_count_the_affinity_decides(monkeypatch, value):
    if value is None:
        monkeypatch.delenv("SLURM_CPUS_PER_TASK", raising=False)
    else:
        monkeypatch.setenv("SLURM_CPUS_PER_TASK", value)
    assert allowed_cpus() == len(os.sched_getaffinity(0))


def test_evolve_with_threads_0_runs_slurm_cpus_per_task_threads(tmp_path):
    env = {**os.environ, "SLURM_CPUS_PER_TASK": "5"}
    res = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "evolve.py"), "resolution=3", "population=3",
         "generations=1", "sim.settle_time=0.02", "sim.cycles=1", "log.rerun=false",
         "log.progress=off", f"hydra.run.dir={tmp_path}"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "torch threads 5" in res.stdout + res.stderr
