"""Progress reports generation, best fitness, evaluations/s and ETA in both modes."""

import logging

import pytest

from torchsoft.telemetry import Progress


def test_lines_mode_logs_generation_best_rate_and_eta(caplog):
    caplog.set_level(logging.INFO, logger="torchsoft.evolution")
    p = Progress(total=3, start=0, mode="lines", every_s=0.0)
    for g in (1, 2, 3):
        p.update(g, best=1.5 * g, evaluations=25)
    p.close()
    last = caplog.records[-1].getMessage()
    assert "generation 3/3" in last and "best 4.5" in last
    assert "evals/s" in last and "ETA" in last


def test_bar_mode_shows_best_and_rate(capsys):
    p = Progress(total=2, start=0, mode="bar")
    p.update(1, best=2.0, evaluations=10)
    p.update(2, best=3.0, evaluations=10)
    p.close()
    err = capsys.readouterr().err
    assert "2/2" in err and "best=3" in err and "evals_s=" in err


def test_unknown_mode_names_the_key():
    with pytest.raises(ValueError, match="log.progress"):
        Progress(total=1, mode="fancy")
