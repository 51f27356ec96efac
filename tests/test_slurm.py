"""The cluster path on a real single-node SLURM (scripts/slurm_local.py; issue 36).

Marked ``slurm``: ``python -m pytest -m slurm -n 0``. It uses the cluster that
``scripts/slurm_local.py up`` runs (its default directory), or, as root on Debian, brings
one up for the session (installing slurm-wlm and munge) and stops it afterwards; else it
skips, saying why. Each sweep point is tiny, so a job takes seconds (the module's fast
tests take ~40 s here, beside other work); the timeout case, also marked slow, waits for
SLURM's warning before a 1-minute limit and its requeue, which SLURM holds for 2 minutes
(BeginTime): ~3.5 minutes.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slurm
LOCAL = [sys.executable, str(ROOT / "scripts" / "slurm_local.py")]
# A point of ~150 generations of a small evaluation: long enough to cancel mid-run
POINT = ["resolution=4", "population=6", "sim.settle_time=0.05", "sim.cycles=2",
         "checkpoint_every=10", "log.rerun=false", "log.progress=lines"]
SLURM = ["hydra/launcher=slurm", "hydra.launcher.cpus_per_task=1", "hydra.launcher.mem_gb=1",
         "hydra.launcher.poll_s=1"]


@pytest.fixture(scope="module")
def slurm_env():
    """The environment for SLURM's commands; the cluster is up while the tests run."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher",
                        reason="no hydra-submitit-launcher (pip install -e '.[cluster]')")
    status = subprocess.run([*LOCAL, "status"], capture_output=True, text=True)
    started = False
    if status.returncode != 0:
        if os.geteuid() != 0:
            pytest.skip("no local SLURM is up and bringing one up needs root "
                        "(sudo python scripts/slurm_local.py up)")
        if not shutil.which("apt-get") and not shutil.which("slurmctld"):
            pytest.skip("no local SLURM is up and this is not a Debian machine (no apt-get)")
        up = subprocess.run([*LOCAL, "up"], capture_output=True, text=True, timeout=900)
        if up.returncode != 0:
            pytest.skip(f"could not bring up SLURM: {up.stderr.strip()}")
        started = True
    conf = re.search(r"export SLURM_CONF=(\S+)", subprocess.run(
        [*LOCAL, "status"], capture_output=True, text=True).stdout).group(1)
    yield {**os.environ, "SLURM_CONF": conf}
    if started:
        subprocess.run([*LOCAL, "down"], capture_output=True, timeout=120)


def sweep(cwd, env, *args, wait=True):
    cmd = [sys.executable, str(ROOT / "scripts" / "evolve.py"), "-m", *SLURM, *POINT, *args]
    if not wait:
        return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def wait_until(check, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if check():
            return
        time.sleep(0.5)
    raise AssertionError(f"timed out waiting for {what}")


def one_sweep_dir(cwd: Path) -> Path:
    dirs = [p for p in (cwd / "multirun").iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_a_request_no_node_can_run_is_refused_in_one_line_before_submitting(tmp_path,
                                                                            slurm_env):
    for override, field in [("hydra.launcher.cpus_per_task=64", "cpus_per_task=64"),
                            ("hydra.launcher.timeout_min=100000", "timeout_min=100000"),
                            ("hydra.launcher.mem_gb=100000", "mem_gb=100000")]:
        res = sweep(tmp_path, slurm_env, "seed=1,2", "generations=2", override)
        assert res.returncode == 1, res.stdout + res.stderr
        assert res.stderr.strip().splitlines() == [
            line for line in res.stderr.strip().splitlines() if "error: hydra.launcher." in line]
        assert field in res.stderr and "Traceback" not in res.stderr
    assert not list(tmp_path.rglob(".submitit"))  # nothing was submitted


def test_a_sweep_is_one_array_a_cancelled_point_resumes_exactly_done_points_are_not_resubmitted(
        tmp_path, slurm_env):
    args = ["seed=1,2", "generations=150", "hydra.launcher.timeout_min=10"]
    proc = sweep(tmp_path, slurm_env, *args, wait=False)
    wait_until(lambda: (tmp_path / "multirun").is_dir() and
               any((tmp_path / "multirun").glob("*/morph-t0-s2-r4/checkpoint.pt")), 300,
               "the second point's first checkpoint")
    root = one_sweep_dir(tmp_path)
    jobs = sorted(p.name for p in (root / ".submitit").iterdir()
                  if re.fullmatch(r"\d+_\d+", p.name))
    assert len(jobs) == 2 and len({j.split("_")[0] for j in jobs}) == 1  # one array
    cancelled = next(j for j in jobs if j.endswith("_1"))
    subprocess.run(["scancel", cancelled], env=slurm_env, check=True)
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 1, out
    assert "Traceback" not in out
    job_line = [line for line in out.splitlines() if f"job {cancelled} " in line]
    assert len(job_line) == 1 and "CANCELLED" in job_line[0], out
    assert "stopped by SIGTERM after generation" in job_line[0], out
    assert out.strip().splitlines()[-1].startswith("1 of 2 jobs did not finish"), out
    point2, point1 = root / "morph-t0-s2-r4", root / "morph-t0-s1-r4"
    assert not list(point2.rglob("*.tmp")) and not (point2 / "run.lock").exists()
    done1 = (point1 / "history.parquet").stat().st_mtime_ns
    before = {p.name for p in (root / ".submitit").iterdir()}

    res = sweep(tmp_path, slurm_env, *args)  # the same command
    said = res.stdout + res.stderr
    assert res.returncode == 0, said
    assert one_sweep_dir(tmp_path) == root
    assert (point1 / "history.parquet").stat().st_mtime_ns == done1  # not recomputed
    # nor resubmitted: the relaunch's array holds the unfinished point alone
    skipped = [ln for ln in said.splitlines() if "; not submitted" in ln]
    assert len(skipped) == 1 and "seed=1 " in skipped[0], said
    assert skipped[0].endswith(f": finished already in {point1.relative_to(tmp_path)}; "
                               "not submitted"), said
    again = [p.name for p in (root / ".submitit").iterdir()
             if p.name not in before and p.is_dir()]  # the job folders (not submission files)
    assert len(again) == 1 and re.fullmatch(r"\d+", again[0]), again  # one job, no array
    res = sweep(tmp_path, slurm_env, *args)  # once more: nothing left to submit
    assert res.returncode == 0, res.stdout + res.stderr
    assert "every point of the sweep has finished already; nothing submitted" in \
        res.stdout + res.stderr
    assert "resuming from generation" in (point2 / "evolve.log").read_text()
    plain = tmp_path / "plain"
    straight = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "evolve.py"), *POINT, "seed=2",
         "generations=150", "threads=1", f"hydra.run.dir={plain}"], cwd=tmp_path,
        capture_output=True, text=True, timeout=600)
    assert straight.returncode == 0, straight.stderr
    assert pq.read_table(point2 / "history.parquet").equals(
        pq.read_table(plain / "history.parquet"))


@pytest.mark.slow  # ~4.5 minutes: SLURM holds a requeued job for 2 minutes before it restarts
def test_a_timeout_is_requeued_and_resumes_and_a_second_sweep_on_it_is_refused(tmp_path,
                                                                               slurm_env):
    args = ["seed=5", "generations=1000000", "hydra.launcher.signal_delay_s=15"]
    # a 2-minute limit: the second sweep's job must start (Python, imports, the lock)
    # before SLURM's warning requeues the first, also on a loaded machine (with 1 minute,
    # beside 4 busy processes on 2 cores, it started after the requeue, took the freed
    # lock and ran on)
    proc = sweep(tmp_path, slurm_env, *args, "hydra.launcher.timeout_min=2", wait=False)
    try:
        wait_until(lambda: any(tmp_path.glob("multirun/*/morph-t0-s5-r4/run.lock")), 300,
                   "the point's run lock")
        point = next(tmp_path.glob("multirun/*/morph-t0-s5-r4"))
        holder = json.loads((point / "run.lock").read_text())
        # the same command again while the first job runs (a longer limit, so that SLURM's
        # warning does not requeue it first; the sweep is the same): refused in one line
        second = sweep(tmp_path, slurm_env, *args, "hydra.launcher.timeout_min=5")
        assert second.returncode == 1, second.stdout + second.stderr
        refused = [line for line in (second.stdout + second.stderr).splitlines()
                   if "is in use by PID" in line]
        assert len(refused) == 1, second.stdout + second.stderr
        assert f"PID {holder['pid']} on host {holder['host']}, SLURM job " \
               f"{holder['slurm_job']}" in refused[0]
        # SIGUSR2 15 s before the 2-minute limit: checkpoint, requeue, resume
        wait_until(lambda: "resuming from generation" in (point / "evolve.log").read_text(),
                   400, "the requeued job's resume")
        log = (point / "evolve.log").read_text()
        assert "caught SIGUSR2" in log
        stopped = int(re.search(r"resuming from generation (\d+)", log).group(1))
        assert stopped > 0
    finally:
        ids = {p.name.split("_")[0] for p in tmp_path.glob("multirun/*/.submitit/*")
               if re.fullmatch(r"\d+(_\d+)?", p.name)}
        subprocess.run(["scancel", *ids], env=slurm_env)
        out, _ = proc.communicate(timeout=300)
    assert "CANCELLED" in out and "Traceback" not in out, out
