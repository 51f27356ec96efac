"""Treatment summaries: counted measures at generation g equal the measures of the
histories cut at g, and the results table reads them there."""

from __future__ import annotations

import math

import pytest

from torchsoft.analysis import (
    best_so_far_holders,
    best_so_far_turnover,
    controller_overtakes,
    linear_trend,
    morphological_overtakes,
    read_history,
    read_run_info,
    results_rows,
    summarize_runs,
    turnover_generations,
)

from .helpers import as_dicts, cross_rows, overtake_rows
from .synthetic import simulate_history, write_history, write_run_json

MEASURES = {
    "turnover": best_so_far_turnover,
    "morph_overtakes": lambda h: len(morphological_overtakes(h)),
    "controller_overtakes": lambda h: len(controller_overtakes(h)),
}


def test_counts_at_a_generation_are_those_of_the_history_cut_there(tmp_path):
    run = tmp_path / "run"
    write_run_json(run, "morph", (1, 2, 3))
    simulate_history(run / "history.parquet", seeds=(1, 2, 3), generations=40, population=6,
                     rng_seed=3, diverge_rate=0.05)
    (s,) = summarize_runs([read_run_info(run)]).values()
    h = read_history(run)
    seen = 0
    for i, (seed, rows) in enumerate(h.trial_slices()):
        assert s.seeds[i] == seed
        for g in (0, 5, 17, 39, -1):
            cut = rows.select(rows.generation <= s.resolve(g))
            for name, fn in MEASURES.items():
                assert s.count_at(name, g)[i] == fn(cut), (name, seed, g)
                seen += fn(cut)
    assert seen > 0
    with pytest.raises(ValueError, match="measure must be one of"):
        s.count_at("overtakes", -1)


def test_results_table_counts_overtakes_up_to_its_generation(tmp_path):
    run = tmp_path / "run"
    write_run_json(run, "morph", (1, 2))
    rows = as_dicts(overtake_rows(), trial=1) + as_dicts(
        [r for r in cross_rows() if r[0] <= 3], trial=2)
    write_history(run / "history.parquet", rows)
    summaries = summarize_runs([read_run_info(run)])
    (s,) = summaries.values()
    # trial 1 overtakes at generation 2; trial 2 at 2 and 3
    assert s.morph_overtakes.tolist() == [[0, 0, 1, 1], [0, 0, 1, 2]]
    ci = dict(n_resamples=200, seed=0)
    (at2,) = results_rows(summaries, 2, **ci)
    (last,) = results_rows(summaries, -1, **ci)
    assert at2["overtakes"] == 1.0 and last["overtakes"] == 1.5
    assert at2["generation"] == 2 and last["generation"] == 3
    a0 = [r for r in rows if r["age"] == 0 and r["generation"] <= 2]
    trend = linear_trend([r["generation"] for r in a0], [r["fitness"] for r in a0])
    assert at2["age0_n"] == len(a0) < last["age0_n"]
    assert math.isclose(at2["age0_slope"], trend.slope)
    (missing,) = results_rows(summaries, 9, **ci)  # not recorded: no count either
    assert math.isnan(missing["overtakes"]) and math.isnan(missing["best_fitness"])


def reference_turnover(generation, ids, morphs, fitness) -> tuple[set[int], list[int]]:
    """Distinct best-so-far morphologies and when each first took it, by plain loops."""
    best, holders, when = -math.inf, set(), []
    for g in sorted(set(generation)):
        rows = [(f, -i, m) for gg, i, m, f in zip(generation, ids, morphs, fitness,
                                                  strict=True) if gg == g]
        f, _, m = max(rows)  # the fittest; among ties the smallest id
        if f > best:
            best = f
            if m not in holders:
                holders.add(m)
                when.append(g)
    return holders, when


@pytest.mark.parametrize("step", [None, 0.25])
def test_turnover_equals_a_plain_loop(tmp_path, step):
    path = tmp_path / "history.parquet"
    simulate_history(path, seeds=(1, 2), generations=50, population=5, rng_seed=2,
                     fitness_step=step)
    for _, h in read_history(path).trial_slices():
        holders, when = reference_turnover(h.generation.tolist(), h.id.tolist(),
                                           h.morph_id.tolist(), h.fitness.tolist())
        assert set(best_so_far_holders(h)[2].tolist()) == holders
        assert best_so_far_turnover(h) == len(holders) > 1
        assert turnover_generations(h).tolist() == when
