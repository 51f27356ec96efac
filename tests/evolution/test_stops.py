"""A run stops early, and says so: dead generations (nothing scorable), and Ctrl-C."""

import logging

import pytest
import torch

from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.stops import PATIENCE, Interrupted, RunFailed


def diverging_for(calls: int, toy):
    """An evaluator whose first ``calls`` batches all diverge, then the toy fitness."""
    count = {"calls": 0}

    def evaluate(robots):
        count["calls"] += 1
        if count["calls"] <= calls:
            return torch.zeros(len(robots)), torch.ones(len(robots), dtype=torch.bool)
        return toy(robots)

    return evaluate


def stop_warnings(caplog):
    return [r.getMessage() for r in caplog.records
            if r.name == "torchsoft.evolution.stops" and r.levelno == logging.WARNING]


def test_a_run_that_never_scores_a_robot_stops_with_a_clear_error(tmp_path, settings, toy,
                                                                   caplog):
    caplog.set_level(logging.WARNING)
    with pytest.raises(RunFailed, match=rf"^trial-3: no new robot could be scored for "
                                        rf"{PATIENCE} generations in a row .*sim\.dt"):
        run_evolution(settings(generations=20), tmp_path, evaluate=diverging_for(10**6, toy))
    warned = stop_warnings(caplog)
    assert len(warned) == PATIENCE  # generations 0 .. PATIENCE-1, one warning each
    assert warned[0].startswith("generation 0, trial-3: none of the 6 new robots could be "
                                "scored (6 diverged, 0 not viable)")


def test_dead_generations_that_pass_only_warn(tmp_path, settings, toy, caplog):
    caplog.set_level(logging.WARNING)
    summary = run_evolution(settings(generations=8), tmp_path,
                            evaluate=diverging_for(PATIENCE - 1, toy))
    assert summary.generations == 8
    assert len(stop_warnings(caplog)) == PATIENCE - 1
    assert all(b > float("-inf") for b in summary.best)


def test_ctrl_c_names_the_generation_and_the_last_checkpoint(tmp_path, settings, toy, caplog):
    count = {"calls": 0}

    def evaluate(robots):  # Ctrl-C during the evaluation of generation 6
        count["calls"] += 1
        if count["calls"] == 7:
            raise KeyboardInterrupt
        return toy(robots)

    s = settings(generations=10, checkpoint_every=4)
    with pytest.raises(Interrupted) as err:
        run_evolution(s, tmp_path, evaluate=evaluate)
    assert isinstance(err.value, KeyboardInterrupt)
    assert (err.value.generation, err.value.checkpoint) == (5, 4)
    caplog.set_level(logging.INFO)
    summary = run_evolution(s, tmp_path, evaluate=toy)
    assert summary.resumed_from == 4
    assert "resuming from generation 4" in caplog.text
