"""Small robot builders and quiet worlds for the physics tests."""

from __future__ import annotations

import torch

import torchsoft as ts

L = 0.01
# The beam model's two physics: VX1 (voxcad-code-2014, the paper's simulator; the default)
# and VX2 (the Voxelyze library). Tests of behaviour both must have run under each.
PRESETS = {"vx1": ts.SimConfig, "vx2": ts.SimConfig.voxelyze2}


def robots(material, phase=None, frequency=1.0, fixed=None) -> ts.Robots:
    """Robots from an int tensor [B, X, Y, Z] (or [X, Y, Z] for one robot)."""
    material = torch.as_tensor(material, dtype=torch.long)
    if material.dim() == 3:
        material = material[None]
        fixed = None if fixed is None else torch.as_tensor(fixed)[None]
    B = material.shape[0]
    if phase is None:
        phase = torch.zeros(material.shape, dtype=torch.float64)
    freq = torch.as_tensor(frequency, dtype=torch.float64).reshape(-1).expand(B).clone()
    return ts.Robots(material=material, phase=phase, frequency=freq, fixed=fixed)


def block(x: int, y: int, z: int, code: int = 1) -> torch.Tensor:
    return torch.full((x, y, z), code, dtype=torch.long)


def vacuum(preset: str = "vx1", **changes) -> ts.SimConfig:
    """No floor, no gravity, no damping, float64, eager: a world for textbook checks, under
    one of PRESETS."""
    base = dict(floor=False, gravity=(0.0, 0.0, 0.0), internal_damping=0.0, global_damping=0.0,
                floor_damping=0.0, dtype="float64", backend="eager")
    base.update(changes)
    return PRESETS[preset](**base)


def random_robots(n: int, grid=(4, 4, 4), seed: int = 0, fill: float = 0.7) -> ts.Robots:
    """n random robots of passive and muscle voxels with random phases and frequencies."""
    g = torch.Generator().manual_seed(seed)
    present = torch.rand((n, *grid), generator=g) < fill
    muscle = torch.rand((n, *grid), generator=g) < 0.5
    material = torch.where(present, torch.where(muscle, 2, 1), 0)
    phase = torch.rand((n, *grid), generator=g, dtype=torch.float64) * 2 - 1
    freq = 5 + 5 * torch.rand(n, generator=g, dtype=torch.float64)
    return ts.Robots(material=material, phase=phase, frequency=freq)
