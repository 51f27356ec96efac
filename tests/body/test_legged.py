"""Random legged robots: viable, connected, standing on legs, seeded, and bad input refused."""

from __future__ import annotations

import pytest
import torch

from torchsoft.body.connectivity import largest_component
from torchsoft.body.legged import legged_robots
from torchsoft.body.viability import is_viable


def make(n=40, r=5, seed=1, **kw):
    return legged_robots(n, r, generator=torch.Generator().manual_seed(seed), **kw)


@pytest.mark.parametrize("r", [3, 5, 10])
def test_bodies_are_viable_connected_and_stand_on_legs(r):
    robots = make(r=r)
    present = robots.material > 0
    assert bool(is_viable(robots.material).all())
    assert torch.equal(largest_component(present), present)
    ground = present[..., 0].flatten(1).sum(1)  # [B] voxels in the lowest layer
    top = present.flatten(1).sum(1)
    assert bool((ground >= 2).all()) and bool((ground < top).all())  # legs, then a torso
    assert bool(((robots.frequency >= 5) & (robots.frequency <= 10)).all())


def test_the_same_seed_gives_the_same_robots_and_another_seed_others():
    a, b, c = make(seed=4), make(seed=4), make(seed=5)
    assert torch.equal(a.material, b.material) and torch.equal(a.phase, b.phase)
    assert not torch.equal(a.material, c.material)


def test_a_wave_controller_advances_phase_along_x():
    robots = make(controller="wave")
    present = robots.material > 0
    x = torch.arange(5, dtype=torch.float32).view(1, 5, 1, 1).expand_as(robots.phase)
    want = (x + 0.5) / 5
    assert float((robots.phase - want)[present].abs().max()) <= 0.05 + 1e-6
    assert bool((robots.phase[~present] == 0).all())


def test_random_phases_span_minus_one_to_one():
    phase = make(controller="random").phase[make(controller="random").material > 0]
    assert float(phase.min()) < -0.9 and float(phase.max()) > 0.9


@pytest.mark.parametrize("kwargs, field", [
    ({"count": 0}, "count"), ({"resolution": 2}, "resolution"),
    ({"controller": "cpg"}, "controller"), ({"muscle_fraction": 0.0}, "muscle_fraction"),
])
def test_bad_input_names_the_field(kwargs, field):
    args = {"count": 2, "resolution": 5, **kwargs}
    with pytest.raises(ValueError, match=field):
        legged_robots(args.pop("count"), args.pop("resolution"),
                      generator=torch.Generator().manual_seed(0), **args)
