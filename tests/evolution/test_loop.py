"""Invariants of the generation loop, read from the history it writes."""

from collections import defaultdict

import pytest

from torchsoft.evolution.run import run_evolution


def _rows(h):
    keys = list(h)
    return [dict(zip(keys, vals, strict=True)) for vals in zip(*h.values(), strict=True)]


@pytest.fixture(scope="module")
def histories(tmp_path_factory, toy, settings, history):
    out = {}
    for protection, threshold in (("none", 0.0), ("morph", 0.0), ("morph", 0.1),
                                  ("control", 0.0)):
        d = tmp_path_factory.mktemp(f"{protection}-{threshold}")
        run_evolution(settings(protection=protection, threshold=threshold, trials=2,
                               generations=6), d, evaluate=toy)
        out[protection, threshold] = _rows(history(d))
    return out


@pytest.mark.parametrize("key", [("none", 0.0), ("morph", 0.0), ("control", 0.0)])
def test_population_survivors_and_pool_sizes(histories, key):
    rows = histories[key]
    pool, kept = defaultdict(int), defaultdict(int)
    for r in rows:
        pool[r["trial"], r["generation"]] += 1
        kept[r["trial"], r["generation"]] += r["survived"]
    assert set(kept.values()) == {6}
    assert {n for (_, g), n in pool.items() if g > 0} == {12}
    assert {n for (_, g), n in pool.items() if g == 0} == {6}
    assert {r["generation"] for r in rows} == set(range(7))


@pytest.mark.parametrize("key", [("none", 0.0), ("morph", 0.0), ("control", 0.0)])
def test_best_fitness_never_decreases(histories, key):
    best = defaultdict(lambda: float("-inf"))
    for r in histories[key]:
        if r["survived"]:
            best[r["trial"], r["generation"]] = max(best[r["trial"], r["generation"]],
                                                    r["fitness"])
    for trial in {t for t, _ in best}:
        curve = [best[trial, g] for g in range(7)]
        assert curve == sorted(curve)


def _expected_age(rows, protection, min_changed):
    """Replays SPEC section 4's age rules from the history alone; yields (row, expected).

    The shape table maps a shape to the age of its latest evaluated individual, written at
    its evaluation: the initial population, then each generation's children in id order
    (child index order)."""
    by_gen = defaultdict(list)
    for r in rows:
        by_gen[r["trial"], r["generation"]].append(r)
    for trial in {r["trial"] for r in rows}:
        table = {r["morph_id"]: r["age"] for r in by_gen[trial, 0]}  # all age 0
        g = 1
        while (trial, g) in by_gen:
            pool = by_gen[trial, g]
            age_now = {r["id"]: r["age"] for r in pool}
            children = sorted((r for r in pool if r["id"] >= g * len(pool) // 2),
                              key=lambda r: r["id"])
            for r in children:
                parent_age = age_now[r["parent_id"]]
                expected = parent_age
                seen = r["morph_id"] in table
                if protection == "control" and r["mutation"] == "control":
                    expected = 0
                if protection == "morph" and r["mutation"] == "body":
                    if not seen and r["voxels_changed"] >= min_changed:
                        expected = 0
                    elif seen:
                        expected = max(parent_age, table[r["morph_id"]])
                table[r["morph_id"]] = expected
                yield r, expected
            g += 1


@pytest.mark.parametrize("key", [("none", 0.0), ("morph", 0.0), ("morph", 0.1),
                                 ("control", 0.0)])
def test_age_rules_per_protection(histories, key):
    protection, threshold = key
    rows = histories[key]
    checked = list(_expected_age(rows, protection, threshold * 4**3))
    assert len(checked) == 2 * 6 * 6
    for r, expected in checked:
        assert r["age"] == expected, r
    resets = sum(r["age"] == 0 for r, _ in checked)
    assert (resets == 0) == (protection == "none")
    # Non-children age by one per generation.
    ages = {(r["trial"], r["id"], r["generation"]): r["age"] for r in rows}
    for (t, i, g), a in ages.items():
        if (t, i, g - 1) in ages:
            assert a == ages[t, i, g - 1] + 1


def test_seed_gives_the_same_initial_population_under_every_protection(histories):
    def init(key):
        return sorted((r["trial"], r["id"], r["morph_id"], r["fitness"])
                      for r in histories[key] if r["generation"] == 0)

    assert init(("none", 0.0)) == init(("morph", 0.0)) == init(("control", 0.0))


def test_batched_trials_equal_single_runs(tmp_path, toy, settings, history):
    run_evolution(settings(seed=3, trials=2), tmp_path / "batch", evaluate=toy)
    batch = history(tmp_path / "batch")
    for seed in (3, 4):
        run_evolution(settings(seed=seed, trials=1), tmp_path / f"s{seed}", evaluate=toy)
        single = history(tmp_path / f"s{seed}")
        rows = [i for i, t in enumerate(batch["trial"]) if t == seed]
        assert {k: [v[i] for i in rows] for k, v in batch.items()} == single


def test_batched_trials_equal_single_runs_with_the_physics(tmp_path, settings, history):
    sim = {"settle_time": 0.02, "cycles": 1.0, "backend": "eager"}
    run_evolution(settings(seed=1, trials=2, resolution=3, population=3, generations=2, sim=sim),
                  tmp_path / "batch")
    batch = history(tmp_path / "batch")
    run_evolution(settings(seed=2, resolution=3, population=3, generations=2, sim=sim),
                  tmp_path / "single")
    single = history(tmp_path / "single")
    rows = [i for i, t in enumerate(batch["trial"]) if t == 2]
    assert {k: [v[i] for i in rows] for k, v in batch.items()} == single
