"""Analysis splits a run of several treatments in one batch into its treatments."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from torchsoft.analysis import (
    champion_at,
    find_run_dirs,
    read_champions,
    read_history,
    read_run_info,
    read_run_infos,
)
from torchsoft.analysis.runs import Treatment
from torchsoft.analysis.summary import summarize_runs
from torchsoft.evolution.run import run_evolution

from ..evolution.conftest import tiny, toy_fitness

MIXED = ["none", {"protection": "morph", "threshold": 0.1}, "control"]
ROOT = Path(__file__).resolve().parents[2]
EXPECTED = [Treatment("control", None, 4), Treatment("morph", 0.1, 4),
            Treatment("none", None, 4)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    run_evolution(tiny(treatments=MIXED, seed=3, trials=2, generations=6), root / "mixed",
                  evaluate=toy_fitness)
    for protection, threshold in (("none", 0.0), ("morph", 0.1), ("control", 0.0)):
        run_evolution(tiny(protection=protection, threshold=threshold, seed=3, trials=2,
                           generations=6), root / "single" / protection, evaluate=toy_fitness)
    return root


def test_a_mixed_run_gives_one_run_info_per_treatment(runs):
    infos = read_run_infos(runs / "mixed")
    assert sorted(i.treatment for i in infos) == EXPECTED
    assert all(i.mixed and i.seeds == (3, 4) for i in infos)
    with pytest.raises(ValueError, match="several treatments; read it with read_run_infos"):
        read_run_info(runs / "mixed")
    single = read_run_infos(runs / "single" / "none")
    assert len(single) == 1 and not single[0].mixed


def test_reading_one_treatment_keeps_only_its_rows(runs):
    whole = read_history(runs / "mixed")
    morph = read_history(runs / "mixed", protection="morph", threshold=0.1)
    none = read_history(runs / "mixed", protection="none")
    assert len(morph) == len(none) == len(whole) // 3
    with pytest.raises(ValueError, match="holds no rows"):
        read_history(runs / "mixed", protection="morph", threshold=0.2)
    alone = read_history(runs / "single" / "morph")
    for name in ("trial", "generation", "id", "age", "fitness", "morph_id"):
        assert np.array_equal(getattr(morph, name), getattr(alone, name))


def test_summaries_of_a_mixed_run_equal_those_of_its_runs_alone(runs):
    mixed = summarize_runs([i for i in read_run_infos(runs / "mixed")])
    alone = summarize_runs([i for d in find_run_dirs([runs / "single"])
                            for i in read_run_infos(d)])
    assert sorted(mixed) == sorted(alone) == EXPECTED
    for t in EXPECTED:
        a, b = mixed[t], alone[t]
        assert a.seeds.tolist() == b.seeds.tolist() == [3, 4]
        assert np.array_equal(a.best, b.best)
        assert np.array_equal(a.turnover, b.turnover)
        assert np.array_equal(a.age0_n, b.age0_n)
        assert np.array_equal(a.age0_mean, b.age0_mean, equal_nan=True)
        assert np.array_equal(a.best_morph_age, b.best_morph_age, equal_nan=True)
    assert not np.array_equal(mixed[EXPECTED[1]].age0_mean, mixed[EXPECTED[2]].age0_mean,
                              equal_nan=True)


def test_each_treatment_has_its_own_champions(runs):
    """A mixed run saves each seed once per treatment: champion_at, given the
    treatment, returns that treatment's robot, the same one its run alone saved."""
    mixed = read_champions([runs / "mixed"])
    for t in EXPECTED:
        alone = read_champions([runs / "single" / t.protection])
        for seed in (3, 4):
            mine = champion_at(mixed, seed, 6, treatment=t)
            ref = champion_at(alone, seed, 6)
            assert mine is not None and mine.belongs_to(t)
            assert mine.fitness == ref.fitness
            assert np.array_equal(mine.material, ref.material)
    assert len({champion_at(mixed, 3, 6, treatment=t).path for t in EXPECTED}) == 3


def test_morphology_figures_show_each_treatments_bodies(runs, tmp_path, monkeypatch):
    """analyze.py draws, for each treatment of a mixed run, that treatment's champions
    (before the fix all three figures showed the best champion of each seed)."""
    spec = importlib.util.spec_from_file_location("analyze_script", ROOT / "scripts" / "analyze.py")
    analyze = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analyze)
    drawn = {}
    monkeypatch.setattr(analyze, "plot_morphology_grid",
                        lambda materials, fitness, path, **kw: drawn.update({path.name: fitness}))
    assert analyze.main([str(runs / "mixed"), "--out", str(tmp_path), "--generations", "6",
                         "--resamples", "50", "--ci-points", "2"]) == 0
    summaries = summarize_runs(read_run_infos(runs / "mixed"))
    assert len(drawn) == 3
    for t, s in summaries.items():
        want = sorted(s.best_at(6).tolist(), reverse=True)
        assert drawn[f"morphologies_{analyze.slug(t.label)}.png"] == [want], t


def test_analyze_says_what_it_read_and_gives_a_verdict(runs, tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("analyze_script", ROOT / "scripts" / "analyze.py")
    analyze = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analyze)
    assert analyze.main([str(runs / "mixed"), "--out", str(tmp_path), "--generations", "6",
                         "--resamples", "50", "--ci-points", "2"]) == 0
    out, err = capsys.readouterr()
    assert "read 1 run directory: 3 treatments, 6 trials in" in out
    assert err.count("2 trials are too few to compare treatments") == 3
    verdicts = [line for line in out.splitlines() if line.startswith("- generation 6: ")]
    assert len(verdicts) == 3  # one per pair
    assert all("exact" in v and "too few trials to tell" in v for v in verdicts)
