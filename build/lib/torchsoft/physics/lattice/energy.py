"""Mechanical energy of a lattice state, for conservation checks.

    E = sum_n m_n |v_n|^2 / 2                       kinetic
      + sum_s k_s (|x_b - x_a| - rest_s)^2 / 2      springs (unactuated rest lengths)
      - sum_n m_n g . x_n                           gravity (free nodes)
      + sum_n k_floor,n depth_n^2 / 2               floor penalty
"""

from __future__ import annotations

import torch

from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice.lattice import DIRECTION_LENGTHS, Lattice, spring_slices, spring_sums
from torchsoft.types import Tensor


def energy(lat: Lattice, x: Tensor, v: Tensor, cfg: SimConfig) -> Tensor:
    """[B] total mechanical energy in joules, with every muscle at rest length."""
    kinetic = 0.5 * (lat.mass * (v * v).sum(0)).flatten(0, 2).sum(0)
    elastic = torch.zeros_like(kinetic)
    for (a, b), k, length in zip(spring_slices(lat.grid), spring_sums(lat.cell_k),
                                 DIRECTION_LENGTHS, strict=True):
        dx = x[(slice(None),) + b] - x[(slice(None),) + a]
        stretch = dx.norm(dim=0) - cfg.voxel_size * length
        elastic = elastic + 0.5 * (k * stretch * stretch).flatten(0, 2).sum(0)
    g = torch.tensor(cfg.gravity, dtype=x.dtype, device=x.device).view(3, 1, 1, 1, 1)
    potential = -(lat.mass * lat.movable * (g * x).sum(0)).flatten(0, 2).sum(0)
    depth = torch.relu(-x[2])
    floor = 0.5 * (lat.contact_k * depth * depth).flatten(0, 2).sum(0)
    return kinetic + elastic + potential + floor
