"""Viability, the material rule, frequency, morphology ids and express."""

import torch

from torchsoft import Robots
from torchsoft.body import (
    express,
    frequency_from_outputs,
    is_viable,
    material_from_outputs,
    morph_id,
)
from torchsoft.genome import GenomeConfig
from torchsoft.types import EMPTY, HARD, MUSCLE, PASSIVE
from torchsoft.variation import init_population


def grid_with(filled: int, muscle: int, r: int = 5) -> torch.Tensor:
    m = torch.zeros(r**3, dtype=torch.long)
    m[:filled] = PASSIVE
    m[:muscle] = MUSCLE
    return m.view(1, r, r, r)


def test_viability_thresholds_at_r5_and_r10():
    # R=5: 10% of 125 = 12.5 -> 13 filled; 5% = 6.25 -> 7 muscle.
    cases = [(13, 7, True), (12, 7, False), (13, 6, False), (125, 125, True), (0, 0, False)]
    for filled, muscle, ok in cases:
        assert bool(is_viable(grid_with(filled, muscle))) is ok, (filled, muscle)
    assert bool(is_viable(grid_with(100, 50, 10)))
    assert not bool(is_viable(grid_with(99, 50, 10)))
    assert not bool(is_viable(grid_with(100, 49, 10)))


def test_material_rule_presence_then_hard_then_muscle_largest_component_only():
    r = 3
    out = torch.full((1, 3, r**3), -0.5)
    out[0, 0, :] = 0.5  # all present
    out[0, 0, 13] = -0.1  # the centre cell is empty
    out[0, 1, :9] = 0.2  # muscle in the first x slab
    out[0, 2, 0] = 0.3  # one hard cell, which wins over muscle
    m = material_from_outputs(out, r).view(-1)
    assert m[13] == EMPTY and m[0] == HARD and bool((m[1:9] == MUSCLE).all())
    assert bool((m[9:13] == PASSIVE).all()) and bool((m[14:] == PASSIVE).all())
    two = material_from_outputs(out[:, :2], r).view(-1)
    assert two[0] == MUSCLE
    islands = torch.full((1, 2, r**3), -0.5)
    islands[0, 0, [0, 1, 26]] = 0.5  # a 2-cell component and a lone corner
    kept = material_from_outputs(islands, r).view(-1)
    assert kept.nonzero().flatten().tolist() == [0, 1]


def test_frequency_is_7_5_plus_5_times_the_clipped_mean():
    out = torch.zeros(4, 2, 8)
    out[1, 1] = 0.2
    out[2, 1] = 0.9
    out[3, 1] = -0.9
    torch.testing.assert_close(frequency_from_outputs(out), torch.tensor([7.5, 8.5, 10.0, 5.0]))


def test_morph_id_is_stable_and_distinguishes_labels_and_shapes():
    m = torch.zeros(3, 5, 5, 5, dtype=torch.long)
    m[1, 0, 0, 0] = MUSCLE
    m[2, 0, 0, 0] = PASSIVE
    ids = morph_id(m)
    assert ids.dtype == torch.long and bool((ids >= 0).all()) and len(set(ids.tolist())) == 3
    assert torch.equal(morph_id(m[1:2]), ids[1:2])
    assert morph_id(torch.zeros(1, 5, 5, 5, dtype=torch.long)) != morph_id(
        torch.zeros(1, 5, 5, 4, dtype=torch.long))
    # golden values: the id must never change between runs, machines or versions
    assert ids.tolist() == GOLDEN


GOLDEN = [2319032636781022901, 2319032641075990199, 2319032638928506550]


def test_morph_id_has_no_collisions_among_random_grids():
    gen = torch.Generator().manual_seed(0)
    m = torch.randint(0, 3, (5000, 5, 5, 5), generator=gen)
    m[:, 0, 0, 0] = torch.arange(5000) % 3
    assert len(set(morph_id(m).tolist())) == len({tuple(x) for x in m.flatten(1).tolist()})


def test_express_gives_valid_robots_at_any_resolution():
    cfg = GenomeConfig()
    g = init_population([torch.Generator().manual_seed(1)], 4, 5, cfg)
    for r in (2, 5, 10):
        robots = express(g, r, cfg)
        assert isinstance(robots, Robots) and robots.material.shape == (4, r, r, r)
        assert bool(((robots.frequency >= 5) & (robots.frequency <= 10)).all())
        assert bool(((robots.phase > -1) & (robots.phase < 1)).all())
