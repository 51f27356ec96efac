"""SIGTERM, SIGUSR1 and SIGUSR2 stop a run at its last whole generation, checkpointed, and
the relaunch resumes it bit for bit (scancel and SLURM's time-limit warning, issue 36)."""

import os
import signal
import subprocess
import sys
import time

import pyarrow.parquet as pq
import pytest

from tests.evolution.conftest import read_history, tiny, toy_fitness
from tests.evolution.test_cli import ROOT, TINY
from torchsoft.evolution.checkpoint import load_checkpoint
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.stops import Stopped


def signalling_fitness(signum, at_call):
    """toy_fitness that sends ``signum`` to this process during its ``at_call``-th call
    (call 0: the initial population), i.e. in the middle of a generation's step."""
    calls = [0]

    def evaluate(robots):
        if calls[0] == at_call:
            os.kill(os.getpid(), signum)
        calls[0] += 1
        return toy_fitness(robots)

    return evaluate


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2])
def test_a_signal_mid_generation_checkpoints_the_last_whole_one_and_resumes_exactly(
        tmp_path, signum):
    settings = tiny(generations=8, checkpoint_every=100)  # no periodic checkpoint before 8
    before = signal.getsignal(signum)
    with pytest.raises(Stopped) as stop:
        run_evolution(settings, tmp_path / "stopped", evaluate=signalling_fitness(signum, 4))
    assert (stop.value.signal, stop.value.generation, stop.value.checkpoint) == (signum, 3, 3)
    assert int(load_checkpoint(tmp_path / "stopped")["generation"]) == 3
    assert not list((tmp_path / "stopped").rglob("*.tmp"))
    assert not (tmp_path / "stopped" / "run.lock").exists()
    assert signal.getsignal(signum) == before  # the run's handler is gone again
    run_evolution(settings, tmp_path / "stopped", evaluate=toy_fitness)
    run_evolution(settings, tmp_path / "straight", evaluate=toy_fitness)
    assert read_history(tmp_path / "stopped") == read_history(tmp_path / "straight")


def test_a_signal_while_the_initial_population_is_evaluated_stops_without_a_checkpoint(
        tmp_path):
    with pytest.raises(Stopped) as stop:
        run_evolution(tiny(), tmp_path, evaluate=signalling_fitness(signal.SIGTERM, 0))
    assert (stop.value.generation, stop.value.checkpoint) == (-1, -1)
    assert load_checkpoint(tmp_path) is None
    run_evolution(tiny(), tmp_path, evaluate=toy_fitness)  # starts over cleanly
    assert max(read_history(tmp_path)["generation"]) == tiny().generations


def test_sigterm_stops_evolve_at_once_with_one_line_and_the_relaunch_resumes(tmp_path):
    run_dir = tmp_path / "run"
    args = [sys.executable, str(ROOT / "scripts" / "evolve.py"), *TINY, "log.rerun=false",
            "checkpoint_every=100000", f"hydra.run.dir={run_dir}"]
    proc = subprocess.Popen([*args, "generations=100000"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not any((run_dir / "champions").glob("*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    took = time.monotonic() - sent
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert took < 10, took  # not SLURM's KillWait of 30 s
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("stopped by SIGTERM after generation ") and line.endswith(
        "; relaunch the same command to resume from it"), err
    last = int(line.split("checkpoint written at generation ")[1].split(";")[0])
    assert last >= 1 and int(load_checkpoint(run_dir)["generation"]) == last
    assert not list(run_dir.rglob("*.tmp"))
    res = subprocess.run([*args, f"generations={last + 2}"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"resuming from generation {last} " in res.stdout + res.stderr
    straight = tmp_path / "straight"
    res = subprocess.run([*args[:-1], f"hydra.run.dir={straight}", f"generations={last + 2}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert pq.read_table(run_dir / "history.parquet").equals(
        pq.read_table(straight / "history.parquet"))
