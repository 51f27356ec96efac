"""fitness.png can mark the paper's published points (analyze.py --paper-points)."""

from __future__ import annotations

import numpy as np

from torchsoft.analysis.figures import plot_fitness_curves


def curves(last: int):
    g = np.arange(last + 1)
    return {"morph t=0 R=5": (g, 10 + g / 100, g, 9 + g / 100, 11 + g / 100)}


def test_points_in_range_are_drawn_and_points_beyond_are_not(tmp_path):
    plain = plot_fitness_curves(curves(1200), tmp_path / "plain.png").read_bytes()
    marked = plot_fitness_curves(curves(1200), tmp_path / "marked.png",
                                 references={"morph t=0 R=5": [(1000, 25.93)]}).read_bytes()
    assert marked != plain
    # a point past the last generation would stretch the axis: it is left out
    beyond = plot_fitness_curves(curves(1200), tmp_path / "beyond.png",
                                 references={"morph t=0 R=5": [(5000, 31.95)]}).read_bytes()
    assert beyond == plain
    other = plot_fitness_curves(curves(1200), tmp_path / "other.png",
                                references={"none R=5": [(1000, 20.99)]}).read_bytes()
    assert other == plain  # no curve of that label


def test_analyze_paper_points_changes_only_the_figure(tmp_path):
    from tests.analysis.test_analyze_script import analyze, make_multirun

    multi = make_multirun(tmp_path)
    outs = {}
    for flag in ((), ("--paper-points",)):
        out = tmp_path / ("marked" if flag else "plain")
        proc = analyze(multi, "--out", out, "--resamples", "50", "--ci-points", "5", *flag)
        assert proc.returncode == 0, proc.stderr
        outs[bool(flag)] = out
    # 12 generations: the paper's points (1000, 5000) are past the data, so nothing is drawn
    assert (outs[True] / "fitness.png").read_bytes() == (outs[False] / "fitness.png").read_bytes()
    assert (outs[True] / "results.md").read_text() == (outs[False] / "results.md").read_text()
