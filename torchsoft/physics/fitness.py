"""Fitness functions: what an evaluation measures, by name or from Python.

A fitness function takes the :class:`Trajectory` of B robots and returns [B] fitness
(higher is better). ``SimConfig.fitness`` names a built-in one or a custom one as
``"package.module:function"``; ``ts.simulate(..., fitness=fn)`` takes a function
directly. Either way the function must score each robot from its own trajectory alone
(a robot's fitness does not depend on the rest of its batch, which the simulator
guarantees for the physics), and ``simulate`` then sets diverged robots to -inf and
robots without voxels to 0.

Built-ins (voxel lengths, measured from the end of each robot's settle to its end):

* ``xy``: the distance its centre of mass travels over the floor (the paper's).
* ``x``: its signed displacement along +x (towards the steps of ``world='steps'``).
* ``lift``: the highest its centre of mass rises above where it was at the settle's end
  (jumping), over the trajectory's samples.
* ``climb``: the height its centre of mass gains, end minus settle end (climbing steps
  or a slope).
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable

import torch

from torchsoft.types import Tensor

Fitness = Callable[["Trajectory"], Tensor]


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """B robots' evaluations, as a fitness function sees them.

    Attributes:
        displacement: [B, 3] centre-of-mass displacement from the settle's end to the
            end, voxel lengths (the simulation's dtype).
        com_settle, com_end: [B, 3] the centre of mass at the settle's end and at the
            end, metres (float64).
        time: [B, S] seconds at each sample, every ``SimConfig.sample_every`` steps from
            the start and at the batch's last step (a robot's clock stops at its end).
        com: [B, S, 3] the centre of mass at each sample, metres (float64).
        touching: [B, S] voxels within their rest contact radius (L / 2) of the ground
            (-1 under a built-in fitness, which does not read it).
        measured: [B, S] bool, the samples from the robot's settle end to its end.
        voxel_centers: [B, X, Y, Z, 3] final voxel centres, metres (NaN where empty).
        present: [B, X, Y, Z] bool, the voxels.
        voxel_size: L, metres.
        diverged: [B] bool (their fitness is set to -inf afterwards).

    S is 0 unless the fitness reads samples (``needs_samples``).
    """

    displacement: Tensor
    com_settle: Tensor
    com_end: Tensor
    time: Tensor
    com: Tensor
    touching: Tensor
    measured: Tensor
    voxel_centers: Tensor
    present: Tensor
    voxel_size: float
    diverged: Tensor

    def take(self, index: Tensor) -> Trajectory:
        """The trajectories of robots ``index`` ([K] long), in that order."""
        return dataclasses.replace(self, **{
            f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), torch.Tensor)})


def distance(tr: Trajectory) -> Tensor:
    """The planar distance travelled by the centre of mass, voxel lengths (``xy``)."""
    d = tr.displacement
    return torch.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def x_distance(tr: Trajectory) -> Tensor:
    """The signed displacement of the centre of mass along +x, voxel lengths (``x``)."""
    return tr.displacement[:, 0]


def lift(tr: Trajectory) -> Tensor:
    """The highest rise of the centre of mass above its height at the settle's end, over
    the samples from the settle's end to the end, voxel lengths (``lift``). 0 for a robot
    that never rises."""
    rise = (tr.com[..., 2] - tr.com_settle[:, None, 2]) / tr.voxel_size  # [B, S]
    rise = torch.where(tr.measured, rise, -torch.inf)
    end = (tr.com_end[:, 2] - tr.com_settle[:, 2]) / tr.voxel_size
    best = torch.maximum(rise.amax(1) if rise.shape[1] else end, end).clamp_min(0.0)
    return best.to(tr.displacement.dtype)


def climb(tr: Trajectory) -> Tensor:
    """The height gained by the centre of mass, settle end to end, voxel lengths
    (``climb``); negative when it ends lower."""
    return tr.displacement[:, 2]


FITNESSES: dict[str, Fitness] = {"xy": distance, "x": x_distance, "lift": lift,
                                 "climb": climb}
# built-ins that read only the settle's end and the end (a custom function gets samples)
UNSAMPLED = (distance, x_distance, climb)


def resolve(name: str) -> Fitness:
    """The fitness function called ``name``: a built-in, or ``"module:function"``.

    Raises:
        ValueError: not a built-in, or an import path that does not give a callable.
    """
    if name in FITNESSES:
        return FITNESSES[name]
    if not isinstance(name, str) or ":" not in name:
        raise ValueError(f"fitness: must be one of {list(FITNESSES)} or 'module:function' "
                         f"(a Python function of a Trajectory returning [B]), got {name!r}")
    module, _, attr = name.partition(":")
    try:
        fn = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"fitness: cannot import {name!r} ({err})") from None
    if not callable(fn):
        raise ValueError(f"fitness: {name!r} is not a function")
    return fn


def needs_samples(fitness: Fitness) -> bool:
    """Whether a fitness function reads the trajectory's samples (custom ones may)."""
    return not any(fitness is f for f in UNSAMPLED)


def needs_contacts(fitness: Fitness) -> bool:
    """Whether it may read the samples' ground contacts (a custom one: no built-in does)."""
    return not any(fitness is f for f in FITNESSES.values())
