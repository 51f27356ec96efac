"""The paper's published numbers: marked on fitness.png, and its Table 1 set beside ours in
results.md (analyze.py --paper-points; torchsoft.analysis.paper and report.table1_markdown)."""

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


def test_analyze_paper_points_adds_the_paper_and_changes_nothing_else(tmp_path):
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
    for name in ("results.csv", "pvalues.csv", "best_by_generation.csv", "trials.csv"):
        assert (outs[True] / name).read_bytes() == (outs[False] / name).read_bytes(), name
    plain, marked = ((outs[f] / "results.md").read_text() for f in (False, True))
    head, beside = marked.split("\n## Beside the paper's Table 1 (R=5)\n")
    rest = beside[beside.index("\n## "):]
    assert head + rest == plain  # the section is added, nothing else changes
    # the synthetic run has none and control at R=5 (its morph has a threshold: not the
    # paper's Table 1 treatment)
    assert "| measure | control R=5 | none R=5 |" not in beside
    assert "| measure | none R=5 | control R=5 | the paper at 5000 (none / control) |" in beside
    assert "| morphological overtakes |" in beside and "| 1.4 / 1.3 |" in beside



def row(treatment, protection, threshold, resolution=5, best=20.0, trials=30):
    r = {"treatment": treatment, "protection": protection, "threshold": threshold,
         "resolution": resolution, "trials": trials, "generation": 1000}
    for i, key in enumerate(("best_fitness", "overtakes", "best_so_far_morphologies",
                             "controller_overtakes")):
        v = best + i
        r |= {key: v, f"{key}_low": v - 0.5, f"{key}_high": v + 0.25}
    return r


def test_table_1_beside_the_paper_takes_only_the_papers_treatments_in_its_order():
    from torchsoft.analysis.report import table1_markdown

    results = [row("control R=5", "control", "", best=22.0),
               row("morph t=0.2 R=5", "morph", 0.2, best=40.0),
               row("morph t=0 R=5", "morph", 0.0, best=27.0),
               row("none R=10", "none", "", resolution=10, best=30.0),
               row("none R=5", "none", "", best=23.0)]

    def between(a, b, p, g=1000):
        return {"test": "between", "a": a, "b": b, "a_generation": g, "b_generation": g, "p": p}

    pvalues = [between("none R=5", "morph t=0 R=5", 0.058),
               between("control R=5", "none R=5", 0.63),
               between("morph t=0 R=5", "control R=5", 0.022),
               between("morph t=0.2 R=5", "none R=5", 0.001),  # not the paper's treatment
               between("none R=5", "morph t=0 R=5", 0.5, g=500)]  # another generation
    lines = table1_markdown(results, pvalues)
    assert lines[0] == ("Generation 1000, 30/30/30 trials (none / morph / control); the paper: "
                        "generation 5000, 30 trials a treatment.")
    assert lines[2] == ("| measure | none R=5 | morph t=0 R=5 | control R=5 "
                        "| the paper at 5000 (none / morph / control) |")
    assert lines[4] == ("| mean best distance | 23.00 [22.50, 23.25] | 27.00 [26.50, 27.25] "
                        "| 22.00 [21.50, 22.25] | 21.72 / 31.95 / 22.05 |")
    assert lines[7] == ("| controller overtakes | 26.00 [25.50, 26.25] | 30.00 [29.50, 30.25] "
                        "| 25.00 [24.50, 25.25] | — / — / 74.5 |")
    assert "The paper's mean best distance at generation 1000: none 20.99, morph 25.93." in lines
    assert lines[-1] == ("Rank-sum p at generation 1000: morph vs none p = 0.058 (the paper: "
                         "6e-06); morph vs control p = 0.022 (the paper: 0.0001); none vs "
                         "control p = 0.63 (the paper: 0.24).")
    assert table1_markdown([results[1], results[3]], pvalues) == []  # none of the paper's
