"""The analysis reads what the evolution really writes (run.json, history, champions).

A tiny real multirun of ``torchsoft.evolution.run.run_evolution`` (all three protections,
a cheap phenotype function in place of the physics) is read back: treatments and seeds
from run.json, one history row per individual and generation, champion files
``champions/trial-<seed>-gen-<g>.npz`` and ``trial-<seed>-final.npz`` with their metadata,
and then scripts/analyze.py end to end.
"""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.evolution.conftest import toy_fitness  # the physics stand-in of the evolution tests
from torchsoft.analysis import (
    champion_at,
    find_run_dirs,
    lineage_overtakes,
    read_champions,
    read_history,
    read_run_info,
    summarize_runs,
)
from torchsoft.analysis.history import BODY, CONTROL, INIT
from torchsoft.analysis.runs import Treatment
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings

from .helpers import found, reference_overtakes, reference_rank_sum_p

ROOT = Path(__file__).resolve().parents[2]
SEEDS = (4, 5, 6)
GENERATIONS, POPULATION, CHECKPOINT = 6, 6, 3


@pytest.fixture(scope="module")
def multirun(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("multirun")
    for i, (protection, threshold) in enumerate((("none", 0.0), ("morph", 0.1),
                                                 ("control", 0.0))):
        s = EvolveSettings(protection=protection, threshold=threshold, resolution=4,
                           seed=SEEDS[0], trials=len(SEEDS), generations=GENERATIONS,
                           population=POPULATION, checkpoint_every=CHECKPOINT,
                           log=LogSettings(progress="off", rerun=False))
        run_evolution(s, root / f"{i}-{protection}", evaluate=toy_fitness)
    return root


def test_run_json_gives_treatment_and_seeds(multirun):
    infos = {i.treatment.protection: i for i in map(read_run_info, find_run_dirs([multirun]))}
    assert sorted(infos) == ["control", "morph", "none"]
    assert infos["morph"].treatment == Treatment("morph", 0.1, 4)
    assert infos["none"].treatment == Treatment("none", None, 4)
    assert all(i.seeds == SEEDS and i.source == "run.json" for i in infos.values())


def test_history_has_every_individual_of_every_generation(multirun):
    for d in find_run_dirs([multirun]):
        h = read_history(read_run_info(d).history)
        per_trial = POPULATION + GENERATIONS * 2 * POPULATION  # init, then parents + children
        assert len(h) == len(SEEDS) * per_trial
        assert set(np.unique(h.trial)) == set(SEEDS)
        assert (h.generation.min(), h.generation.max()) == (0, GENERATIONS)
        keys = np.stack([h.trial, h.generation, h.id], axis=1)
        assert len(np.unique(keys, axis=0)) == len(h)  # no duplicated rows
        assert (h.mutation >= 0).all()  # every mutation string is known
        assert ((h.mutation == INIT) == (h.parent_id == -1)).all()  # init rows persist
        assert (h.mutation[h.generation == 0] == INIT).all()


def test_champion_files_are_read_with_their_metadata(multirun):
    for d in find_run_dirs([multirun]):
        names = sorted(p.name for p in (d / "champions").glob("*.npz"))
        expected = sorted([f"trial-{s}-gen-{g:06d}.npz" for s in SEEDS
                           for g in range(0, GENERATIONS + 1, CHECKPOINT)]
                          + [f"trial-{s}-final.npz" for s in SEEDS])
        assert names == expected
        champions = read_champions([d])
        assert len(champions) == len(names)
        assert {c.trial for c in champions} == set(SEEDS)
        assert {c.generation for c in champions} == set(range(0, GENERATIONS + 1, CHECKPOINT))
        h = read_history(read_run_info(d).history)
        for seed in SEEDS:
            for g in (0, CHECKPOINT, GENERATIONS):
                c = champion_at(champions, seed, g)
                assert c is not None and c.generation == g and c.material.shape == (4, 4, 4)
                # the saved champion is the trial's best of that generation's rows
                rows = (h.trial == seed) & (h.generation == g)
                assert c.fitness == pytest.approx(h.fitness[rows].max())


def test_summary_best_matches_the_champions(multirun):
    runs = [read_run_info(d) for d in find_run_dirs([multirun])]
    for t, s in summarize_runs(runs).items():
        champions = read_champions(s.run_dirs)
        best = s.best_at(-1)
        for seed, b in zip(s.seeds, best, strict=True):
            assert champion_at(champions, int(seed), GENERATIONS).fitness == pytest.approx(b), t


def test_analyze_script_on_the_real_multirun(multirun, tmp_path):
    spec = importlib.util.spec_from_file_location("analyze_script", ROOT / "scripts" / "analyze.py")
    analyze = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(analyze)
    out = tmp_path / "analysis"
    rc = analyze.main([str(multirun), "--out", str(out), "--generations", "3", "-1",
                       "--resamples", "100", "--ci-points", "4", "--top", "3",
                       "--morph-generations", "0", "6"])
    assert rc == 0
    labels = ["none_R4", "morph_t0.1_R4", "control_R4"]
    expected = {"results.md", "results.csv", "pvalues.csv", "best_fitness.csv", "fitness.png",
                *(f"waterfall_{t}.png" for t in labels),
                *(f"morphologies_{t}.png" for t in labels)}
    assert expected <= {p.name for p in out.iterdir()}
    text = (out / "results.md").read_text()
    assert all(t in text for t in ("none R=4", "morph t=0.1 R=4", "control R=4"))
    # The numbers, against the run's own files read without torchsoft.analysis: the
    # final champions' recorded fitness, and the best history row per trial and generation.
    best: dict[str, dict[tuple[int, int], float]] = {}
    final: dict[str, list[float]] = {}
    for d in sorted(multirun.iterdir()):
        run = json.loads((d / "run.json").read_text())
        label = {"none": "none R=4", "morph": "morph t=0.1 R=4", "control": "control R=4"}[
            run["protection"]]
        h = pq.read_table(d / "history.parquet").to_pydict()
        rows = best.setdefault(label, {})
        for seed, g, f in zip(h["trial"], h["generation"], h["fitness"], strict=True):
            rows[seed, g] = max(rows.get((seed, g), -np.inf), f)
        final[label] = []
        for seed in SEEDS:
            with np.load(d / "champions" / f"trial-{seed}-final.npz") as z:
                final[label].append(json.loads(str(z["metadata"]))["fitness"])
    with open(out / "results.csv") as f:
        results = {r["treatment"]: r for r in csv.DictReader(f)}
    for label, fitness in final.items():
        assert float(results[label]["best_fitness"]) == pytest.approx(np.mean(fitness))
        assert np.mean(fitness) == pytest.approx(
            np.mean([best[label][seed, GENERATIONS] for seed in SEEDS]))
    with open(out / "pvalues.csv") as f:
        between = [r for r in csv.DictReader(f) if r["test"] == "between"]
    assert len(between) == 2 * 3
    for r in between:
        g = int(r["a_generation"])
        a = [best[r["a"]][seed, g] for seed in SEEDS]
        b = [best[r["b"]][seed, g] for seed in SEEDS]
        assert float(r["a_mean"]) == pytest.approx(np.mean(a))
        assert float(r["p"]) == pytest.approx(reference_rank_sum_p(a, b))


def test_lineage_overtakes_of_real_histories_equal_the_reference(multirun):
    children = 0
    for d in find_run_dirs([multirun]):
        for _, h in read_history(read_run_info(d).history).trial_slices():
            children += int(((h.mutation == BODY) | (h.mutation == CONTROL)).sum())
            for child_kind, side_kind in ((BODY, CONTROL), (CONTROL, BODY)):
                got = lineage_overtakes(h, child_kind=child_kind, side_kind=side_kind)
                assert found(got) == reference_overtakes(h, child_kind, side_kind)
    assert children > 0
