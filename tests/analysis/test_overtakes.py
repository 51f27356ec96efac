"""Lineage overtakes (SPEC section 5): hand-made histories with known answers, the mirror
symmetry of morphological and controller overtakes, and the vectorised count equals a
slow, obvious reference on random stand-in evolution runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torchsoft.analysis import (
    controller_overtakes,
    lineage_overtakes,
    morphological_overtakes,
    read_history,
)
from torchsoft.analysis.history import BODY, CONTROL

from .helpers import (
    A,
    B,
    C,
    Row,
    cross_rows,
    found,
    history,
    life,
    overtake_rows,
    reference_overtakes,
)
from .synthetic import simulate_history

NEG = -math.inf


def swapped(rows: list[Row]) -> list[Row]:
    """The same history with every body mutation a controller one and vice versa."""
    swap = {"body": "control", "control": "body", "init": "init"}
    return [(g, i, p, m, swap[k], a, f) for g, i, p, m, k, a, f in rows]


def test_controller_readaptation_that_passes_the_parent_counts_once():
    # child 2's side leads at generations 2 and 3; it counts once, at 2
    assert found(morphological_overtakes(history(overtake_rows()))) == [(0, 2, 2)]


def test_a_remade_shape_that_was_never_behind_is_no_overtake():
    rows = (life(0, -1, "init", 5.0, range(5), morph=A)
            + life(1, -1, "init", 2.0, range(5), morph=B)
            + life(2, 0, "body", 3.0, [1], morph=C)  # behind, never readapted, dies
            + life(3, 1, "body", 6.0, range(2, 5), morph=C))  # re-makes C, born above 1
    h = history(rows)
    # By shape, C (6 at g2) passes A (5) after a C child started below A: the old artefact.
    at2 = h.generation == 2
    assert h.fitness[at2 & (h.morph_id == C)].max() > h.fitness[at2 & (h.morph_id == A)].max()
    assert len(morphological_overtakes(h)) == 0


def test_a_to_b_and_b_to_a_are_two_children_each_counted_once():
    assert found(morphological_overtakes(history(cross_rows()))) == [(0, 2, 2), (1, 4, 3)]
    # without c2's readaptation only c1 counts: the shape pair is not counted both ways
    rows = [r for r in cross_rows() if r[1] != 5]
    assert found(morphological_overtakes(history(rows))) == [(0, 2, 2)]


def test_two_children_of_the_same_shape_pair_are_two_overtakes():
    rows = cross_rows() + life(6, 0, "body", 2.0, range(1, 5), morph=B) + life(
        7, 6, "control", 5.5, range(3, 5), morph=B)
    assert found(morphological_overtakes(history(rows))) == [(0, 2, 2), (1, 4, 3), (0, 6, 3)]


@pytest.mark.parametrize("birth", [6.0, 5.0])  # fitter at birth; a tie is not below
def test_a_child_not_born_below_its_parent_is_no_overtake(birth):
    rows = (life(0, -1, "init", 5.0, range(4))
            + life(1, 0, "body", birth, range(1, 4), morph=B)
            + life(2, 1, "control", 7.0, range(2, 4), morph=B))
    assert len(morphological_overtakes(history(rows))) == 0
    below = [(g, i, p, m, k, a, 4.0 if i == 1 else f) for g, i, p, m, k, a, f in rows]
    assert found(morphological_overtakes(history(below))) == [(0, 1, 2)]


def test_the_parent_side_readapts_too():
    rows = (life(0, -1, "init", 5.0, range(4))
            + life(1, 0, "control", 7.0, range(2, 4))  # p's side reaches 7
            + life(2, 0, "body", 3.0, range(1, 4), morph=B)
            + life(3, 2, "control", 6.0, [2], morph=B)
            + life(4, 2, "control", 7.0, [3], morph=B))  # 7 ties 7: not fitter
    assert len(morphological_overtakes(history(rows))) == 0


def test_the_parent_side_excludes_its_ancestors_and_siblings():
    rows = (life(0, -1, "init", 9.0, range(4))
            + life(1, 0, "control", 5.0, range(4))  # p, a controller child of 0
            + life(5, 0, "control", 8.0, range(1, 4))  # p's sibling
            + life(2, 1, "body", 3.0, range(1, 4), morph=B)
            + life(3, 2, "control", 6.0, range(2, 4), morph=B))  # passes p, not 0 or 5
    assert found(morphological_overtakes(history(rows))) == [(1, 2, 2)]


def test_both_sides_must_have_a_living_member():
    rows = (life(0, -1, "init", 5.0, range(2))  # p dies after generation 1
            + life(9, -1, "init", 1.0, range(4))
            + life(1, 0, "control", NEG, range(2, 4))  # p's side, diverged: not living
            + life(2, 0, "body", 3.0, range(1, 4), morph=B)
            + life(3, 2, "control", 6.0, range(2, 4), morph=B))
    assert len(morphological_overtakes(history(rows))) == 0


def test_only_controller_descendants_are_the_childs_side():
    rows = (life(0, -1, "init", 5.0, range(4))
            + life(1, 0, "body", 3.0, range(1, 4), morph=B)
            + life(2, 1, "body", 6.0, range(2, 4), morph=C))  # a new body: not 1's side
    assert len(morphological_overtakes(history(rows))) == 0


def test_diverged_parents_and_children():
    # nothing is below a diverged parent
    rows = (life(0, -1, "init", NEG, range(3)) + life(1, 0, "body", 3.0, range(1, 3), morph=B)
            + life(2, 1, "control", 6.0, [2], morph=B))
    assert len(morphological_overtakes(history(rows))) == 0
    # a diverged child is below, and its readapted side can still pass
    rows = (life(0, -1, "init", 5.0, range(3)) + life(1, 0, "body", NEG, range(1, 3), morph=B)
            + life(2, 1, "control", 6.0, [2], morph=B))
    assert found(morphological_overtakes(history(rows))) == [(0, 1, 2)]


def test_controller_overtake_through_a_new_body():
    rows = (life(0, -1, "init", 5.0, range(4))
            + life(1, 0, "control", 4.0, range(1, 4))  # a new controller, below
            + life(2, 1, "body", 6.0, range(2, 4), morph=B)  # on a new body it passes 0
            + life(3, 0, "control", 1.0, range(3, 4)))  # below, never passes
    h = history(rows)
    assert found(controller_overtakes(h)) == [(0, 1, 2)]
    assert len(morphological_overtakes(h)) == 0  # 2 was born above 1


MADE = {
    "overtake_rows": overtake_rows(),
    "cross": cross_rows(),
    "diverged": life(0, -1, "init", 5.0, range(3)) + life(1, 0, "body", NEG, range(1, 3))
    + life(2, 1, "control", 6.0, [2]),
}


@pytest.mark.parametrize("name", sorted(MADE))
def test_controller_overtakes_mirror_morphological_ones(name):
    rows = MADE[name]
    morph = found(morphological_overtakes(history(rows)))
    assert morph  # each case has at least one
    assert found(controller_overtakes(history(swapped(rows)))) == morph
    assert found(morphological_overtakes(history(swapped(rows)))) == found(
        controller_overtakes(history(rows)))


def test_kinds_must_be_body_and_control():
    with pytest.raises(ValueError, match="child_kind and side_kind"):
        lineage_overtakes(history(overtake_rows()), child_kind=BODY, side_kind=BODY)


@pytest.mark.parametrize("rng_seed, step", [(3, None), (6, 0.1), (7, 0.1)])
def test_vectorised_overtakes_equal_the_reference(tmp_path, rng_seed, step):
    path = tmp_path / "history.parquet"
    simulate_history(path, seeds=(1, 2, 3), generations=60, population=6, rng_seed=rng_seed,
                     diverge_rate=0.05, fitness_step=step)
    totals = {BODY: 0, CONTROL: 0}
    late = ties = 0
    for _, h in read_history(path).trial_slices():
        ids, first = np.unique(h.id, return_index=True)
        parent = np.searchsorted(ids, h.parent_id[first]).clip(0, len(ids) - 1)
        ties += int(np.sum((h.parent_id[first] >= 0) & (h.fitness[first] == h.fitness[first][
            parent])))
        for child_kind, side_kind in ((BODY, CONTROL), (CONTROL, BODY)):
            want = reference_overtakes(h, child_kind, side_kind)
            got = found(lineage_overtakes(h, child_kind=child_kind, side_kind=side_kind))
            assert got == want, (child_kind, rng_seed)
            totals[child_kind] += len(got)
            born: dict[int, int] = {}
            for i, g in zip(h.id.tolist(), h.generation.tolist(), strict=True):
                born.setdefault(i, g)
            late += sum(g > born[c] + 1 for _, c, g in got)
    assert totals[BODY] > 0 and totals[CONTROL] > 0  # the comparison saw overtakes
    assert late > 0  # and some that took more than one generation
    assert ties > 0 or step is None  # rounded fitness gives children tied with their parent


def test_parent_links_that_form_a_cycle_are_refused():
    rows = (life(0, -1, "init", 5.0, range(3)) + life(1, 2, "control", 4.0, range(1, 3))
            + life(2, 1, "control", 3.0, range(1, 3)))
    with pytest.raises(ValueError, match="cycle"):
        morphological_overtakes(history(rows))
