"""The shape every physics model presents to simulate.py, and the table of models.

A model is built from a chunk of robots and a SimConfig; simulate.py then runs the
evaluation (settle, events, divergence, fitness) through this small surface only:

    model.dt, model.end_steps, model.settle_steps, model.exists   [B] per robot
    state = model.rest_state()            every robot at rest on the floor
    state = model.advance(state, frozen, k0, n)   n steps from step k0
    state, diverged = model.run(state, diverged, k0, n)   the same, with divergence checks
    model.center_of_mass(state)           [3, B] float64
    model.voxel_centers(state)            [3, X, Y, Z, B], NaN where empty
    state, diverged = model.contain(state, diverged)
    model.frame(state)                    a trace frame: dict of [..., B] tensors

Models: 'beam' (physics/beam/, the default: Voxelyze's rigid voxels and beams) and
'lattice' (physics/lattice/: the 8-corner-node spring lattice).
"""

from __future__ import annotations

from typing import Any, Protocol

from torchsoft.physics import cpu_kernel
from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import Robots
from torchsoft.types import Tensor


class Model(Protocol):
    name: str

    @property
    def batch_size(self) -> int: ...
    @property
    def dt(self) -> Tensor: ...
    @property
    def end_steps(self) -> Tensor: ...
    @property
    def settle_steps(self) -> Tensor: ...
    @property
    def exists(self) -> Tensor: ...

    def rest_state(self) -> Any: ...
    def advance(self, state: Any, frozen: Tensor, k0: int, n: int) -> Any: ...
    def run(self, state: Any, diverged: Tensor, k0: int, n: int) -> tuple[Any, Tensor]: ...
    def center_of_mass(self, state: Any) -> Tensor: ...
    def voxel_centers(self, state: Any) -> Tensor: ...
    def contain(self, state: Any, diverged: Tensor) -> tuple[Any, Tensor]: ...
    def frame(self, state: Any) -> dict[str, Tensor]: ...


def run_checked(model: Model, state: Any, diverged: Tensor, k0: int, n: int,
                check_every: int) -> tuple[Any, Tensor]:
    """``model.run`` from ``advance`` and ``contain``: n steps from step k0, the diverged
    robots frozen, with ``contain`` at every multiple of ``check_every`` on the way (a
    robot that diverges is reset and frozen there)."""
    k, end = k0, k0 + n
    while k < end:
        stop = min(end, (k // check_every + 1) * check_every)
        state = model.advance(state, diverged, k, stop - k)
        k = stop
        if k % check_every == 0:
            state, diverged = model.contain(state, diverged)
    return state, diverged


def build_model(robots: Robots, cfg: SimConfig) -> Model:
    """The model ``cfg.model`` of a chunk of robots."""
    if cfg.model == "beam":
        from torchsoft.physics.beam.model import BeamModel

        return BeamModel.build(robots, cfg)
    from torchsoft.physics.lattice.model import LatticeModel

    return LatticeModel.build(robots, cfg)


def physics_code(cfg: SimConfig) -> str:
    """Which code evaluates ``cfg`` on the CPU: the model and its kernel's source digest,
    e.g. 'beam:3f2a9c01d4e7' (the eager path mirrors the kernel bit for bit). Champions
    record it, so a replay that differs can say whether the code changed."""
    if cfg.model == "beam":
        from torchsoft.physics.beam import native
    else:
        from torchsoft.physics.lattice import native
    return f"{cfg.model}:{cpu_kernel.source_digest(native.SOURCE)}"


def evaluation_steps(robots: Robots, cfg: SimConfig) -> Tensor:
    """[B] long, the number of steps of each robot's evaluation under ``cfg``.

    Only the static body is built (its dt sets the count), not the stepper nor the beam
    model's self-collision candidates, which the simulation that follows builds anyway.
    """
    robots = robots.to(cfg.torch_device)
    if cfg.model == "beam":
        from torchsoft.physics.beam.body import build_body

        return build_body(robots, cfg).end_steps
    from torchsoft.physics.lattice.lattice import build_lattice

    return build_lattice(robots, cfg).end_steps
