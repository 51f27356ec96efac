"""Mechanical energy of a beam-model state, for conservation checks.

    E = sum_v (m |v|^2 + I |w|^2) / 2                                     kinetic
      + sum_links [ E A e^2 / (2 L0) + a2 (t2x - t1x)^2 / 2
                    + b3 (t1y^2 + t1y t2y + t2y^2) + b3 (t1z^2 + t1z t2z + t2z^2) ]  links
      - sum_v m g . x                                                       gravity
      + sum_v k_floor depth^2 / 2                                           floor

with the link's chord-frame extension e and end rotations t1, t2 (links.py), whose
gradients are the link forces; muscles at rest size. (Without SimConfig.volumetric:
Voxelyze's volumetric stress reads the previous step's transverse strains and is no
energy's gradient.)
"""

from __future__ import annotations

import torch

from torchsoft.physics.beam.body import BeamBody
from torchsoft.physics.beam.links import LinkTerms, link_forces
from torchsoft.physics.beam.step import BeamState
from torchsoft.physics.config import SimConfig
from torchsoft.types import Tensor


def energy(body: BeamBody, state: BeamState, cfg: SimConfig) -> Tensor:
    """[B] total mechanical energy in joules, with every muscle at rest size."""
    L = cfg.voxel_size
    m = cfg.density * L**3
    inertia = m * L * L / 6.0
    present = body.present.to(state.x.dtype)
    kinetic = 0.5 * (present * (m * (state.v * state.v).sum(0)
                                + inertia * (state.w * state.w).sum(0))).flatten(0, 2).sum(0)
    size = torch.ones_like(present)
    terms = LinkTerms.of(L, cfg.poisson_ratio)
    *_, history, strain = link_forces(body, terms, state.x, state.q, size, state.history, L)
    e, t1, t2 = history.extension, history.rot_a, history.rot_b
    E = body.link_E
    links = (0.5 * E * terms.area * e * strain + 0.5 * E * terms.a2 * (t2[0] - t1[0]) ** 2
             + E * terms.b3 * (t1[1] ** 2 + t1[1] * t2[1] + t2[1] ** 2)
             + E * terms.b3 * (t1[2] ** 2 + t1[2] * t2[2] + t2[2] ** 2))
    g = torch.tensor(cfg.gravity, dtype=state.x.dtype, device=state.x.device).view(3, 1, 1, 1, 1)
    potential = -(present * m * (g * state.x).sum(0)).flatten(0, 2).sum(0)
    depth = torch.relu(0.5 * L - state.x[2])
    floor = 0.5 * (body.floor_k * depth * depth).flatten(0, 2).sum(0)
    return kinetic + links.flatten(0, 3).sum(0) + potential + floor
