"""One process at a time in a run directory (issue 36): a second one is refused in one line
naming the holder's host and PID; a lock left by a dead holder is taken over."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from tests.evolution.conftest import tiny, toy_fitness
from tests.evolution.test_cli import ROOT, TINY, evolve
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.run_lock import LOCK, RunBusy, RunLock, read_holder

HOLD = ("import sys, time; from torchsoft.evolution.run_lock import RunLock; "
        "RunLock(sys.argv[1]).__enter__(); print('held', flush=True); time.sleep(120)")


@pytest.fixture
def holder(tmp_path):
    """A live process (its Popen) holding tmp_path/run."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path / "run")], cwd=ROOT,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    yield proc
    proc.kill()
    proc.wait()


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_second_process_is_refused_naming_the_holders_host_and_pid(tmp_path, holder):
    with pytest.raises(RunBusy) as busy:
        run_evolution(tiny(), tmp_path / "run", evaluate=toy_fitness)
    message = str(busy.value)
    assert f"in use by PID {holder.pid} on host {socket.gethostname()}" in message
    assert "\n" not in message
    assert read_holder(tmp_path / "run")["pid"] == holder.pid  # the holder keeps it


def test_the_lock_of_a_killed_holder_is_taken_over(tmp_path, holder):
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert read_holder(tmp_path / "run")["pid"] == holder.pid  # left behind
    run_evolution(tiny(), tmp_path / "run", evaluate=toy_fitness)
    assert (tmp_path / "run" / "history.parquet").is_file()
    assert not (tmp_path / "run" / LOCK).exists()  # released at the end


def test_a_stale_record_of_a_gone_pid_on_this_host_is_taken_over(tmp_path):
    (tmp_path / LOCK).write_text(json.dumps(
        {"host": socket.gethostname(), "pid": dead_pid(), "slurm_job": None, "since": 0}))
    with RunLock(tmp_path):
        assert read_holder(tmp_path)["pid"] == os.getpid()


def test_a_record_of_another_host_is_refused_unless_it_is_this_slurm_job(tmp_path,
                                                                         monkeypatch):
    (tmp_path / LOCK).write_text(json.dumps(
        {"host": "node-17", "pid": 4242, "slurm_job": "77_3", "since": time.time()}))
    monkeypatch.setenv("SLURM_JOB_ID", "78")
    with pytest.raises(RunBusy, match=r"PID 4242 on host node-17, SLURM job 77_3.*delete"):
        RunLock(tmp_path).__enter__()
    # the same array task, requeued onto another node, takes its own lock back
    monkeypatch.setenv("SLURM_ARRAY_JOB_ID", "77")
    monkeypatch.setenv("SLURM_ARRAY_TASK_ID", "3")
    with RunLock(tmp_path):
        assert read_holder(tmp_path)["slurm_job"] == "77_3"


def test_evolve_on_a_busy_run_dir_exits_2_with_one_line_and_leaves_it_alone(tmp_path,
                                                                            holder):
    run_dir = tmp_path / "run"
    before = sorted(p.name for p in run_dir.iterdir())
    res = evolve(*TINY, f"hydra.run.dir={run_dir}")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0, res.stderr
    assert res.stderr.startswith(f"error: run directory {str(run_dir)!r} is in use by PID "
                                 f"{holder.pid} on host {socket.gethostname()}"), res.stderr
    assert sorted(p.name for p in run_dir.iterdir()) == before  # no .hydra/, no log
