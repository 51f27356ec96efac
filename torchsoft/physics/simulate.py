"""Placeholder while the integrator lands (replaced in the physics commit)."""

from __future__ import annotations

import dataclasses

from torchsoft.types import Tensor


@dataclasses.dataclass(frozen=True)
class Trace:
    time: Tensor
    nodes: Tensor


@dataclasses.dataclass(frozen=True)
class SimResult:
    fitness: Tensor
    displacement: Tensor
    voxel_centers: Tensor
    diverged: Tensor
    trace: Trace | None = None


def simulate(robots, cfg=None, record_every=None):
    raise NotImplementedError("physics integrator not yet written")
