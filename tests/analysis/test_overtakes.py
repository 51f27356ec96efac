"""Overtakes: hand-made histories with known counts, and the vectorised count equals a
slow, obvious per-pair reference on stand-in evolution runs."""

from __future__ import annotations

import numpy as np

from torchsoft.analysis import (
    controller_lineage,
    controller_overtakes,
    morphological_overtakes,
    read_history,
)
from torchsoft.analysis.history import BODY, CONTROL

from .helpers import A, B, C, history, overtake_rows
from .synthetic import simulate_history


def test_constructed_overtake_counts_once():
    pairs = morphological_overtakes(history(overtake_rows()))
    assert pairs.tolist() == [[A, C]]


def test_parent_never_overtaken_counts_zero():
    rows = [r for r in overtake_rows() if r[3] != C]  # only B -> D, and D stays below B
    assert len(morphological_overtakes(history(rows))) == 0


def test_repeated_body_mutation_to_the_same_shape_counts_once():
    rows = overtake_rows() + [(3, 9, 0, C, "body", 0, 2.0)]  # A makes C again, below A
    assert morphological_overtakes(history(rows)).tolist() == [[A, C]]


def test_child_that_starts_above_its_parent_is_no_overtake():
    rows = [(g, i, p, m, mut, a, 5.5 if i == 2 else f) for g, i, p, m, mut, a, f in
            overtake_rows()]
    assert len(morphological_overtakes(history(rows))) == 0


def test_overtake_needs_the_parent_morphology_still_present():
    rows = [r for r in overtake_rows() if not (r[3] == A and r[0] >= 2)]  # A dies after g1
    assert len(morphological_overtakes(history(rows))) == 0


def test_controller_lineage_passes_through_body_mutations_only():
    h = history(overtake_rows())
    lineage = dict(zip(h.id.tolist(), controller_lineage(h).tolist(), strict=True))
    # 2 is a body child of 0: same controller. 3 and 4 are controller children: new ones.
    assert lineage == {0: 0, 1: 1, 2: 0, 5: 1, 3: 3, 4: 4}


def test_controller_overtake_counts_new_controllers_that_pass_their_parent():
    rows = [
        (0, 0, -1, A, "init", 0, 5.0),
        (1, 0, -1, A, "init", 1, 5.0),
        (1, 1, 0, A, "control", 1, 4.0),  # new controller, below its parent's lineage
        (2, 0, -1, A, "init", 2, 5.0),
        (2, 1, 0, A, "control", 2, 4.0),
        (2, 2, 1, B, "body", 2, 6.0),  # lineage 1 on a new body passes lineage 0
        (3, 0, -1, A, "init", 3, 5.0),
        (3, 2, 1, B, "body", 3, 6.0),
        (3, 3, 0, A, "control", 3, 1.0),  # lineage 3 starts below and never passes
    ]
    assert controller_overtakes(history(rows)).tolist() == [[0, 1]]
    # The body mutation 1 -> 2 makes B from A and starts above it: no morphological one.
    assert len(morphological_overtakes(history(rows))) == 0


def reference_overtakes(h, kind: str) -> set[tuple[int, int]]:
    """Per-pair loops over generations, straight from the SPEC's words."""
    group = h.morph_id if kind == "morph" else controller_lineage(h)
    best: dict[tuple[int, int], float] = {}
    for g, x, f in zip(h.generation.tolist(), group.tolist(), h.fitness.tolist(), strict=True):
        best[(g, x)] = max(best.get((g, x), -np.inf), f)
    first: dict[int, int] = {}
    for row, i in enumerate(h.id.tolist()):
        first.setdefault(i, row)
    want = BODY if kind == "morph" else CONTROL
    gens = sorted(set(h.generation.tolist()))
    found = set()
    for row in first.values():
        if h.mutation[row] != want or int(h.parent_id[row]) not in first:
            continue
        g0 = int(h.generation[row])
        p, c = int(group[first[int(h.parent_id[row])]]), int(group[row])
        if p == c or (g0, p) not in best or not best[(g0, c)] < best[(g0, p)]:
            continue
        for g in gens:
            if g > g0 and (g, p) in best and (g, c) in best and best[(g, c)] > best[(g, p)]:
                found.add((p, c))
                break
    return found


def test_vectorised_overtakes_equal_the_reference(tmp_path):
    path = tmp_path / "history.parquet"
    simulate_history(path, seeds=(1, 2, 3, 4), generations=60, population=6, rng_seed=3)
    total = 0
    for _, h in read_history(path).trial_slices():
        for kind, fn in (("morph", morphological_overtakes), ("control", controller_overtakes)):
            got = {tuple(p) for p in fn(h).tolist()}
            assert got == reference_overtakes(h, kind), kind
            total += len(got)
    assert total > 0  # the comparison saw some overtakes
