"""Evaluate a batch of robots: settle, actuate, and measure how far each one walks.

Each robot runs with its own time step and its own duration (settle_time + cycles/f),
so its result does not depend on what else is in the batch: the batch steps in
lockstep, and a robot whose evaluation is over (or that diverged) is frozen with a
zero time step. Three backends run the same physics: 'eager' (step.py, plain tensor
ops on any device, the reference), 'native' (native_step.cpp, a fused CPU kernel that
runs many steps per call) and 'triton' (triton_step.py, the fused GPU kernel). Between
events (the settle's end, divergence checks, trace frames) the backend advances the
state; the events themselves run here.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import warnings
from collections.abc import Callable

import torch

from torchsoft.physics import native
from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice import (
    Lattice,
    build_lattice,
    corner_mean,
    spring_slices,
    spring_sums,
)
from torchsoft.physics.robots import Robots
from torchsoft.physics.step import make_step
from torchsoft.types import Tensor


@dataclasses.dataclass(frozen=True)
class Trace:
    """Recorded frames of a simulation, every ``record_every`` steps.

    Attributes:
        time: [F, B] seconds since the start, per robot (stops at the robot's end).
        nodes: [F, B, NX, NY, NZ, 3] corner-node positions, metres.
        present: [B, X, Y, Z] bool, the voxels.
    """

    time: Tensor
    nodes: Tensor
    present: Tensor

    def voxel_centers(self) -> Tensor:
        """[F, B, X, Y, Z, 3] voxel centres (mean of 8 corners), NaN where empty."""
        c = corner_mean(self.nodes, 2)
        return torch.where(self.present[None, ..., None], c, torch.nan)


@dataclasses.dataclass(frozen=True)
class SimResult:
    """Outcome of :func:`simulate` for B robots.

    Attributes:
        fitness: [B] voxel lengths; -inf for diverged robots.
        displacement: [B, 3] centre-of-mass displacement, settle end -> run end, voxel lengths.
        voxel_centers: [B, X, Y, Z, 3] final voxel centres in metres (NaN where empty
            and for diverged robots).
        diverged: [B] bool.
        dt: [B] seconds, each robot's time step.
        steps: [B] long, each robot's number of steps.
        trace: frames, when ``record_every`` was given.
    """

    fitness: Tensor
    displacement: Tensor
    voxel_centers: Tensor
    diverged: Tensor
    dt: Tensor
    steps: Tensor
    trace: Trace | None = None


def simulate(robots: Robots, cfg: SimConfig | None = None, *,
             record_every: int | None = None) -> SimResult:
    """Simulate every robot for its settle plus ``cfg.cycles`` actuation cycles.

    Args:
        robots: B robots on one grid.
        cfg: world and evaluation settings; defaults to the paper's.
        record_every: record node positions every this many steps into ``trace``.
    """
    cfg = cfg or SimConfig()
    if not isinstance(robots, Robots):
        raise ValueError(f"robots: expected ts.Robots, got {type(robots).__name__}")
    if record_every is not None and not (isinstance(record_every, int) and record_every >= 1):
        raise ValueError(f"record_every: must be an int >= 1 or None, got {record_every!r}")
    robots = robots.to(cfg.torch_device)
    B = robots.batch_size
    backend = resolve_backend(cfg)
    lattices = (build_lattice(robots[i:i + cfg.chunk_size], cfg)
                for i in range(0, B, cfg.chunk_size))  # built one chunk at a time
    frames = None
    if record_every is not None:  # every chunk's trace needs the longest robot's frames
        lattices = list(lattices)
        frames = max(int(lat.end_steps.max()) for lat in lattices) // record_every + 1
    parts = [_run_sorted(lat, cfg, backend, record_every, frames) for lat in lattices]
    out = {k: torch.cat([p[k] for p in parts], -1) for k in parts[0]}
    trace = None
    if record_every is not None:
        trace = Trace(time=out["time"], nodes=out["nodes"].permute(0, 5, 2, 3, 4, 1),
                      present=robots.present)
    return SimResult(
        fitness=out["fitness"],
        displacement=out["displacement"].T,
        voxel_centers=out["centers"].permute(4, 1, 2, 3, 0),
        diverged=out["diverged"],
        dt=out["dt"],
        steps=out["steps"],
        trace=trace,
    )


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
        from torchsoft.physics.triton_step import TritonStepper  # imports triton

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


def center_of_mass(lat: Lattice, x: Tensor) -> Tensor:
    """[3, B] mass-weighted mean node position, in float64.

    Summed with a running (sequential) sum over the nodes, so that a robot's result is
    bit-identical however many robots share the batch.
    """
    mass = lat.mass.flatten(0, 2).double()  # [N, B]
    total = mass.cumsum(0)[-1].clamp_min(1e-30)
    return (x.flatten(1, 3).double() * mass).cumsum(1)[:, -1] / total


def edge_strain(lat: Lattice, x: Tensor, voxel_size: float) -> Tensor:
    """[B] the largest |length / rest - 1| over the axis-aligned springs of each robot."""
    worst = torch.zeros(lat.batch_size, dtype=x.dtype, device=x.device)
    k_all = spring_sums(lat.cell_k)
    for (a, b), k in list(zip(spring_slices(lat.grid), k_all, strict=True))[:3]:
        d = x[(slice(None),) + b] - x[(slice(None),) + a]
        strain = ((d * d).sum(0).sqrt() / voxel_size - 1).abs() * (k > 0)
        worst = torch.maximum(worst, strain.flatten(0, 2).amax(0))
    return worst


def _run_sorted(lat: Lattice, cfg: SimConfig, backend: str, record_every: int | None,
                frames: int | None) -> dict[str, Tensor]:
    """Run a chunk with its robots ordered by duration, so that tiles of the native
    kernel hold robots that finish together; results come back in the input order."""
    order = torch.argsort(lat.end_steps, stable=True)
    inverse = torch.argsort(order)
    lat = lat.take(order)
    out = _run(lat, cfg, _stepper(lat, cfg, backend), record_every, frames)
    return {k: v[..., inverse] for k, v in out.items()}


def _run(lat: Lattice, cfg: SimConfig, advance: Advance, record_every: int | None,
         frames: int | None) -> dict[str, Tensor]:
    """Run one chunk to the end of its longest evaluation (or of the trace)."""
    x = lat.rest_x.clone()
    v = torch.zeros_like(x)
    B = lat.batch_size
    diverged = torch.zeros(B, dtype=torch.bool, device=x.device)
    com_settle = center_of_mass(lat, x)
    settle_marks = set(lat.settle_steps.tolist())
    last = int(lat.end_steps.max()) if B else 0
    if record_every is not None:
        last = max(last, (frames - 1) * record_every)
    events = settle_marks | set(range(0, last + 1, cfg.check_every)) | {last}
    if record_every is not None:
        events |= set(range(0, last + 1, record_every))
    nodes, times = [], []
    k = 0
    for event in sorted(e for e in events if 0 <= e <= last):
        x, v = advance(x, v, diverged, k, event - k)
        k = event
        if k > 0 and (k % cfg.check_every == 0 or k == last):
            x, v, diverged = _contain(lat, x, v, diverged, cfg)
        if k in settle_marks:
            com_settle = torch.where(lat.settle_steps == k, center_of_mass(lat, x), com_settle)
        if record_every is not None and k % record_every == 0 and len(nodes) < frames:
            nodes.append(x.clone())
            times.append(torch.clamp(lat.end_steps, max=k).double() * lat.dt.double())

    com_end = center_of_mass(lat, x)
    disp = ((com_end - com_settle) / cfg.voxel_size).to(x.dtype)  # [3, B]
    fit = torch.sqrt(disp[0] * disp[0] + disp[1] * disp[1]) if cfg.fitness == "xy" else disp[0]
    fit = torch.where(diverged, -torch.inf, torch.where(lat.exists, fit, 0.0))
    disp = torch.where(diverged, torch.nan, disp)
    centers = torch.where(diverged, torch.nan, _voxel_centers(lat, x))
    out = {"fitness": fit, "displacement": disp, "centers": centers, "diverged": diverged,
           "dt": lat.dt, "steps": lat.end_steps}
    if record_every is not None:
        out["nodes"] = torch.stack(nodes)  # [F, 3, NX, NY, NZ, B]
        out["time"] = torch.stack(times).to(x.dtype)  # [F, B]
    return out


def _voxel_centers(lat: Lattice, x: Tensor) -> Tensor:
    """[3, X, Y, Z, B] centres of the voxels, NaN where empty."""
    return torch.where(lat.cell_k > 0, corner_mean(x, 1), torch.nan)


def _contain(lat: Lattice, x: Tensor, v: Tensor, diverged: Tensor,
             cfg: SimConfig) -> tuple[Tensor, Tensor, Tensor]:
    """Mark robots with non-finite state or runaway strain diverged, and reset them.

    A diverged robot is put back to rest and frozen, so its NaNs or huge numbers never
    reach the arithmetic of the others (they share vectorised loops, not values).
    """
    finite = torch.isfinite(x).flatten(0, 3).all(0) & torch.isfinite(v).flatten(0, 3).all(0)
    bad = ~finite
    safe_x = torch.where(finite, x, lat.rest_x)
    bad |= edge_strain(lat, safe_x, cfg.voxel_size) > cfg.max_strain
    diverged = diverged | bad
    x = torch.where(diverged, lat.rest_x, x)
    v = torch.where(diverged, torch.zeros_like(v), v)
    return x, v, diverged
