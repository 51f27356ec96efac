"""The corner-node lattice behind simulate.py's model interface (see physics/model.py).

Three backends advance the same lattice: 'eager' (step.py, plain tensor ops on any
device, the reference), 'native' (native_step.cpp, a fused CPU kernel that runs many
steps per call) and 'triton' (triton_step.py, the fused GPU kernel).
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from collections.abc import Callable

import torch

from torchsoft.physics.checked import run_checked
from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice import native
from torchsoft.physics.lattice.lattice import (
    Lattice,
    build_lattice,
    corner_mean,
    spring_slices,
    spring_sums,
)
from torchsoft.physics.lattice.step import make_step
from torchsoft.physics.robots import Robots
from torchsoft.types import Tensor

State = tuple[Tensor, Tensor]  # node positions and velocities, [3, NX, NY, NZ, B] each


def resolve_backend(cfg: SimConfig) -> str:
    """The backend that runs: 'auto' picks the fused kernel of the device when it can."""
    on_cpu = cfg.torch_device.type == "cpu"
    if cfg.backend == "native":
        if not on_cpu:
            raise ValueError("backend: 'native' runs on the CPU; use 'triton', 'eager' or "
                             "'auto' on CUDA")
        if not native.available():
            raise ValueError("backend: 'native' needs a C++ compiler (g++); use 'eager'")
        return "native"
    if cfg.backend == "triton":
        if not _triton_installed():
            raise ValueError("backend: 'triton' needs the triton package (installed with "
                             "CUDA builds of torch); use 'eager'")
        if on_cpu and os.environ.get("TRITON_INTERPRET") != "1":
            raise ValueError("backend: 'triton' runs on CUDA; on the CPU only in Triton's "
                             "interpreter (TRITON_INTERPRET=1, slow); use 'native' or 'auto'")
        return "triton"
    if cfg.backend == "auto":
        if on_cpu and native.available():
            return "native"
        if not on_cpu and _triton_installed() and not _triton_failed:
            return "triton"
    return "eager"


_triton_failed = False  # set when 'auto' had to fall back: do not retry every call


def _triton_installed() -> bool:
    return importlib.util.find_spec("triton") is not None


Advance = Callable[[Tensor, Tensor, Tensor, int, int], tuple[Tensor, Tensor]]


def _stepper(lat: Lattice, cfg: SimConfig, backend: str) -> Advance:
    """A function that advances (x, v) from step k0 by n steps, given frozen robots."""
    if backend == "native":
        kernel = native.NativeStepper(lat, cfg)

        def advance_native(x, v, frozen, k0, n):
            kernel.advance(x, v, frozen, k0, n)
            return x, v

        return advance_native

    if backend == "triton":
        from torchsoft.physics.lattice.triton_step import TritonStepper  # imports triton

        gpu_kernel = TritonStepper(lat, cfg)
        state = {"launched": False, "fallback": None}

        def advance_triton(x, v, frozen, k0, n):
            if state["fallback"] is not None:
                return state["fallback"](x, v, frozen, k0, n)
            try:
                gpu_kernel.advance(x, v, frozen, k0, n)
            except Exception as err:  # the first launch compiles; x and v are untouched
                if state["launched"] or cfg.backend != "auto":
                    raise
                warnings.warn(f"backend 'auto': the Triton kernel failed to build or launch "
                              f"({type(err).__name__}: {err}); running the eager tensor path "
                              "instead. Set backend='triton' to see the error.",
                              RuntimeWarning, stacklevel=2)
                global _triton_failed
                _triton_failed = True
                state["fallback"] = _stepper(lat, cfg, "eager")
                return state["fallback"](x, v, frozen, k0, n)
            state["launched"] = True
            return x, v

        return advance_triton

    step = make_step(lat.grid, cfg)
    dt64, f64 = lat.dt.double(), lat.frequency.double()

    def advance_eager(x, v, frozen, k0, n):
        for k in range(k0, k0 + n):
            t = k * dt64
            running = (k < lat.end_steps) & ~frozen
            angle = (2 * torch.pi) * torch.frac(f64 * t)
            actuating = (t >= cfg.settle_time - 1e-12).to(x.dtype)
            x, v = step(lat, x, v, torch.sin(angle).to(x.dtype), torch.cos(angle).to(x.dtype),
                        actuating, (lat.dt * running).to(x.dtype))
        return x, v

    return advance_eager


def edge_strain(lat: Lattice, x: Tensor, voxel_size: float) -> Tensor:
    """[B] the largest |length / rest - 1| over the axis-aligned springs of each robot."""
    worst = torch.zeros(lat.batch_size, dtype=x.dtype, device=x.device)
    k_all = spring_sums(lat.cell_k)
    for (a, b), k in list(zip(spring_slices(lat.grid), k_all, strict=True))[:3]:
        d = x[(slice(None),) + b] - x[(slice(None),) + a]
        strain = ((d * d).sum(0).sqrt() / voxel_size - 1).abs() * (k > 0)
        worst = torch.maximum(worst, strain.flatten(0, 2).amax(0))
    return worst


class LatticeModel:
    """B robots as corner-node spring lattices (one chunk of a batch)."""

    name = "lattice"

    def __init__(self, lat: Lattice, cfg: SimConfig, backend: str) -> None:
        self.lat = lat
        self.cfg = cfg
        self.backend = backend
        self._advance: Advance | None = None

    @staticmethod
    def build(robots: Robots, cfg: SimConfig) -> LatticeModel:
        return LatticeModel(build_lattice(robots, cfg), cfg, resolve_backend(cfg))

    @property
    def batch_size(self) -> int:
        return self.lat.batch_size

    @property
    def dt(self) -> Tensor:
        return self.lat.dt

    @property
    def end_steps(self) -> Tensor:
        return self.lat.end_steps

    @property
    def settle_steps(self) -> Tensor:
        return self.lat.settle_steps

    @property
    def exists(self) -> Tensor:
        return self.lat.exists

    def rest_state(self) -> State:
        x = self.lat.rest_x.clone()
        return x, torch.zeros_like(x)

    def advance(self, state: State, frozen: Tensor, k0: int, n: int) -> State:
        if self._advance is None:  # built once per chunk (the native kernel packs its tiles)
            self._advance = _stepper(self.lat, self.cfg, self.backend)
        return self._advance(state[0], state[1], frozen, k0, n)

    def run(self, state: State, diverged: Tensor, k0: int, n: int) -> tuple[State, Tensor]:
        """``advance`` with ``contain`` every cfg.check_every steps (model.run_checked)."""
        return run_checked(self, state, diverged, k0, n, self.cfg.check_every)

    def center_of_mass(self, state: State) -> Tensor:
        """[3, B] mass-weighted mean node position, in float64, with a running (sequential)
        sum over the nodes, so that a robot's result is bit-identical whatever the batch."""
        mass = self.lat.mass.flatten(0, 2).double()  # [N, B]
        total = mass.cumsum(0)[-1].clamp_min(1e-30)
        return (state[0].flatten(1, 3).double() * mass).cumsum(1)[:, -1] / total

    def voxel_centers(self, state: State) -> Tensor:
        """[3, X, Y, Z, B] centres of the voxels (mean of 8 corners), NaN where empty."""
        return torch.where(self.lat.cell_k > 0, corner_mean(state[0], 1), torch.nan)

    def contain(self, state: State, diverged: Tensor) -> tuple[State, Tensor]:
        """Mark robots with non-finite state or runaway strain diverged, and reset them.

        A diverged robot is put back to rest and frozen, so its NaNs or huge numbers never
        reach the arithmetic of the others (they share vectorised loops, not values).
        """
        x, v = state
        lat = self.lat
        finite = torch.isfinite(x).flatten(0, 3).all(0) & torch.isfinite(v).flatten(0, 3).all(0)
        safe_x = torch.where(finite, x, lat.rest_x)
        bad = ~finite | (edge_strain(lat, safe_x, self.cfg.voxel_size) > self.cfg.max_strain)
        diverged = diverged | bad
        x = torch.where(diverged, lat.rest_x, x)
        v = torch.where(diverged, torch.zeros_like(v), v)
        return (x, v), diverged

    def frame(self, state: State) -> dict[str, Tensor]:
        """One trace frame: the corner nodes [3, NX, NY, NZ, B] and the voxel centres."""
        return {"nodes": state[0].clone(), "positions": corner_mean(state[0], 1)}
