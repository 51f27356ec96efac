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

Models, in :data:`MODELS`: 'beam' (physics/beam/, the default: Voxelyze's rigid voxels
and beams) and 'lattice' (physics/lattice/: the 8-corner-node spring lattice). Both
models import their stepping with divergence checks from physics/checked.py, below this.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from torchsoft.physics import cpu_kernel
from torchsoft.physics.beam import model as beam_model
from torchsoft.physics.beam import native as beam_native
from torchsoft.physics.beam.body import build_body
from torchsoft.physics.beam.model import BeamModel
from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice import model as lattice_model
from torchsoft.physics.lattice import native as lattice_native
from torchsoft.physics.lattice.lattice import build_lattice
from torchsoft.physics.lattice.model import LatticeModel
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


@dataclass(frozen=True, slots=True)
class ModelKind:
    """What simulate.py and the runs need of one physics model.

    Fields:
        build: (robots, cfg) -> the model of a chunk of robots.
        resolve_backend: cfg -> the backend that runs it ('auto' resolved).
        end_steps: (robots, cfg) -> [B] long, each robot's evaluation in steps, from the
            static body alone (not the stepper nor the self-collision candidates).
        source: its native kernel's C++ source (the physics code's digest).
    """

    build: Callable[[Robots, SimConfig], Model]
    resolve_backend: Callable[[SimConfig], str]
    end_steps: Callable[[Robots, SimConfig], Tensor]
    source: Path


MODELS = {
    "beam": ModelKind(BeamModel.build, beam_model.resolve_backend,
                      lambda robots, cfg: build_body(robots, cfg).end_steps, beam_native.SOURCE),
    "lattice": ModelKind(LatticeModel.build, lattice_model.resolve_backend,
                         lambda robots, cfg: build_lattice(robots, cfg).end_steps,
                         lattice_native.SOURCE),
}


def build_model(robots: Robots, cfg: SimConfig) -> Model:
    """The model ``cfg.model`` of a chunk of robots."""
    return MODELS[cfg.model].build(robots, cfg)


def resolve_backend(cfg: SimConfig) -> str:
    """The backend that runs ``cfg.model``: 'auto' picks the fastest one that works here.

    Both models have the eager tensor path and a 'native' CPU kernel; the lattice has a
    'triton' (CUDA) kernel too.
    """
    return MODELS[cfg.model].resolve_backend(cfg)


def physics_code(cfg: SimConfig) -> str:
    """Which code evaluates ``cfg`` on the CPU: the model and its kernel's source digest,
    e.g. 'beam:3f2a9c01d4e7' (the eager path mirrors the kernel bit for bit). Champions
    record it, so a replay that differs can say whether the code changed."""
    return f"{cfg.model}:{cpu_kernel.source_digest(MODELS[cfg.model].source)}"


def evaluation_steps(robots: Robots, cfg: SimConfig) -> Tensor:
    """[B] long, the number of steps of each robot's evaluation under ``cfg``.

    Only the static body is built (its dt sets the count), not the stepper nor the beam
    model's self-collision candidates, which the simulation that follows builds anyway.
    """
    return MODELS[cfg.model].end_steps(robots.to(cfg.torch_device), cfg)

