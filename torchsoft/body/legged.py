"""Random legged robots: a seeded family of walkers for comparing physics engines.

Each robot is a rectangular torso slab held above the floor by two or more one-voxel legs
under its corners (and sometimes mid-edges). Every voxel is muscle or passive tissue at
random; the controller is either random phases in (-1, 1) cycles, or a travelling wave
along x (phase = x / X cycles, plus a little noise). The frequency is uniform in 5-10 Hz.
Bodies are face-connected and viable (Cheney et al. 2018's robot encoding) by construction.
"""

from __future__ import annotations

import torch

from torchsoft.body.viability import is_viable
from torchsoft.physics.robots import Robots
from torchsoft.types import MUSCLE, PASSIVE

CONTROLLERS = ("random", "wave")


def legged_robots(count: int, resolution: int = 5, *, generator: torch.Generator,
                  controller: str = "random", muscle_fraction: float = 0.5) -> Robots:
    """``count`` random legged robots in an R^3 grid.

    Args:
        count: B, the number of robots.
        resolution: R >= 3, the grid edge in voxels.
        generator: the random stream; the same seed gives the same robots.
        controller: 'random' (independent phases) or 'wave' (a wave along +x).
        muscle_fraction: probability that a voxel is muscle.
    """
    if not isinstance(count, int) or count < 1:
        raise ValueError(f"count: must be an int >= 1, got {count!r}")
    if not isinstance(resolution, int) or resolution < 3:
        raise ValueError(f"resolution: must be an int >= 3, got {resolution!r}")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: must be one of {list(CONTROLLERS)}, got {controller!r}")
    if not 0 < muscle_fraction <= 1:
        raise ValueError(f"muscle_fraction: must be in (0, 1], got {muscle_fraction!r}")
    bodies = []
    while len(bodies) < count:
        body = _body(resolution, generator, muscle_fraction)  # [X, Y, Z]
        if bool(is_viable(body[None])[0]):
            bodies.append(body)
    material = torch.stack(bodies)  # [B, X, Y, Z]
    shape = material.shape
    noise = torch.rand(shape, generator=generator, dtype=torch.float64)
    if controller == "random":
        phase = noise * 2 - 1
    else:
        x = (torch.arange(resolution, dtype=torch.float64) + 0.5) / resolution
        phase = x.view(1, -1, 1, 1).expand(shape) + 0.1 * (noise - 0.5)
    phase = torch.where(material > 0, phase, torch.zeros_like(phase))
    frequency = 5 + 5 * torch.rand(count, generator=generator, dtype=torch.float64)
    return Robots(material=material, phase=phase.float(), frequency=frequency.float())


def _randint(lo: int, hi: int, generator: torch.Generator) -> int:
    """Uniform int in [lo, hi]."""
    return int(torch.randint(lo, hi + 1, (1,), generator=generator))


def _body(r: int, generator: torch.Generator, muscle_fraction: float) -> torch.Tensor:
    occupied = torch.zeros(r, r, r, dtype=torch.bool)  # [X, Y, Z]
    leg_height = _randint(1, max(1, r // 2), generator)
    thickness = _randint(1, max(1, r - leg_height - 1), generator)
    sx, sy = _randint(max(2, r // 2), r, generator), _randint(max(2, r // 2), r, generator)
    x0, y0 = _randint(0, r - sx, generator), _randint(0, r - sy, generator)
    x1, y1 = x0 + sx - 1, y0 + sy - 1
    occupied[x0:x1 + 1, y0:y1 + 1, leg_height:leg_height + thickness] = True
    feet = [(x0, y0), (x1, y0), (x0, y1), (x1, y1)]
    mid = [((x0 + x1) // 2, y0), ((x0 + x1) // 2, y1), (x0, (y0 + y1) // 2), (x1, (y0 + y1) // 2)]
    legs = [f for f in feet if bool(torch.rand(1, generator=generator) < 0.8)]
    legs += [m for m in mid if bool(torch.rand(1, generator=generator) < 0.25)]
    if len(set(legs)) < 2:
        legs = [feet[0], feet[3]]
    for x, y in set(legs):
        occupied[x, y, :leg_height] = True
    muscle = torch.rand(r, r, r, generator=generator) < muscle_fraction
    material = torch.where(muscle, MUSCLE, PASSIVE) * occupied
    return material.long()
