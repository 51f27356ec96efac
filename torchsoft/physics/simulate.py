"""Evaluate a batch of robots: settle, actuate, and measure how far each one walks.

Each robot runs with its own time step and its own duration (settle_time + cycles/f),
so its result does not depend on what else is in the batch: the batch steps in
lockstep, and a robot whose evaluation is over (or that diverged) is frozen with a
zero time step. Large batches are split into equal chunks (padded with empty robots)
so that one compiled step serves them all.
"""

from __future__ import annotations

import dataclasses
import functools

import torch

from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice import Lattice, build_lattice
from torchsoft.physics.robots import Robots
from torchsoft.physics.step import StepFn, make_step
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
        n = self.nodes
        c = sum(n[:, :, i:n.shape[2] - 1 + i, j:n.shape[3] - 1 + j, k:n.shape[4] - 1 + k]
                for i in (0, 1) for j in (0, 1) for k in (0, 1)) / 8.0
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
    compiled = _use_compiled(cfg, B)
    n_chunks = -(-B // cfg.chunk_size)
    chunk = -(-B // n_chunks)
    lattices = [build_lattice(_pad(robots[i:i + chunk], chunk if compiled else 0), cfg)
                for i in range(0, B, chunk)]
    frames = None
    if record_every is not None:
        frames = max(int(lat.end_steps.max()) for lat in lattices) // record_every + 1
    step = _step_fn(robots.grid, cfg, compiled)
    parts = [_run(lat, cfg, step, record_every, frames) for lat in lattices]
    parts = [{k: v[..., : min(chunk, B - i * chunk)] for k, v in p.items()}
             for i, p in enumerate(parts)]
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


def _use_compiled(cfg: SimConfig, batch: int) -> bool:
    return cfg.backend == "compiled"


def _pad(robots: Robots, size: int) -> Robots:
    """Pad a batch with empty robots up to ``size`` (no-op when already that big)."""
    missing = size - robots.batch_size
    if missing <= 0:
        return robots
    empty = Robots(
        material=torch.zeros((missing, *robots.grid), dtype=robots.material.dtype,
                             device=robots.device),
        phase=torch.zeros((missing, *robots.grid), dtype=robots.phase.dtype, device=robots.device),
        frequency=torch.ones(missing, dtype=robots.frequency.dtype, device=robots.device),
        fixed=None if robots.fixed is None else torch.zeros(
            (missing, *robots.grid), dtype=torch.bool, device=robots.device),
    )
    return Robots.cat([robots, empty])


@functools.lru_cache(maxsize=32)
def _step_fn(grid: tuple[int, int, int], cfg: SimConfig, compiled: bool) -> StepFn:
    step = make_step(grid, cfg)
    if compiled:
        step = torch.compile(step, dynamic=False, fullgraph=True)
    return step


def center_of_mass(lat: Lattice, x: Tensor) -> Tensor:
    """[3, B] mass-weighted mean node position."""
    total = lat.mass.flatten(0, 2).sum(0).clamp_min(1e-30)
    return (x * lat.mass).flatten(1, 3).sum(1) / total


def edge_strain(lat: Lattice, x: Tensor) -> Tensor:
    """[B] the largest |length / rest - 1| over the axis-aligned springs of each robot."""
    from torchsoft.physics.lattice import spring_slices, spring_sums

    worst = torch.zeros(lat.batch_size, dtype=x.dtype, device=x.device)
    k_all = spring_sums(lat.cell_k)
    for (a, b), k in list(zip(spring_slices(lat.grid), k_all, strict=True))[:3]:
        d = x[(slice(None),) + b] - x[(slice(None),) + a]
        strain = ((d * d).sum(0).sqrt() / _voxel_size(lat) - 1).abs() * (k > 0)
        worst = torch.maximum(worst, strain.flatten(0, 2).amax(0))
    return worst


def _voxel_size(lat: Lattice) -> float:
    return float(lat.rest_x[0, 1, 0, 0, 0] - lat.rest_x[0, 0, 0, 0, 0])


def _run(lat: Lattice, cfg: SimConfig, step: StepFn, record_every: int | None,
         frames: int | None) -> dict[str, Tensor]:
    """Run one chunk to the end of its longest evaluation."""
    x = lat.rest_x.clone()
    v = torch.zeros_like(x)
    B = lat.batch_size
    dev, dtype = x.device, x.dtype
    dt64 = lat.dt.double()
    f64 = lat.frequency.double()
    diverged = torch.zeros(B, dtype=torch.bool, device=dev)
    com_settle = center_of_mass(lat, x)
    settle_marks = set(lat.settle_steps.tolist())
    n_steps = int(lat.end_steps.max()) if frames is None else (frames - 1) * record_every
    n_steps = max(n_steps, int(lat.end_steps.max()))
    nodes, times = [], []

    def record(k: int) -> None:
        nodes.append(x.clone())
        times.append(torch.minimum(torch.full_like(dt64, k), lat.end_steps.double()) * dt64)

    for k in range(n_steps + 1):
        if k in settle_marks:
            com_settle = torch.where(lat.settle_steps == k, center_of_mass(lat, x), com_settle)
        if record_every is not None and k % record_every == 0 and len(nodes) < frames:
            record(k)
        if k == n_steps:
            break
        if k % cfg.check_every == 0 and k > 0:
            x, v, diverged = _contain(lat, x, v, diverged, cfg)
        t = k * dt64
        running = (k < lat.end_steps) & ~diverged
        angle = (2 * torch.pi) * torch.frac(f64 * t)
        actuating = (t >= cfg.settle_time - 1e-12).to(dtype)
        x, v = step(lat, x, v, torch.sin(angle).to(dtype), torch.cos(angle).to(dtype), actuating,
                    (lat.dt * running).to(dtype))
    x, v, diverged = _contain(lat, x, v, diverged, cfg)

    com_end = center_of_mass(lat, x)
    disp = (com_end - com_settle) / cfg.voxel_size  # [3, B]
    fit = disp[:2].norm(dim=0) if cfg.fitness == "xy" else disp[0]
    fit = torch.where(diverged, -torch.inf, torch.where(lat.exists, fit, 0.0))
    disp = torch.where(diverged, torch.nan, disp)
    centers = _voxel_centers(lat, x)
    centers = torch.where(diverged, torch.nan, centers)
    out = {"fitness": fit, "displacement": disp, "centers": centers, "diverged": diverged,
           "dt": lat.dt, "steps": lat.end_steps}
    if record_every is not None:
        out["nodes"] = torch.stack(nodes)  # [F, 3, NX, NY, NZ, B]
        out["time"] = torch.stack(times).to(dtype)  # [F, B]
    return out


def _voxel_centers(lat: Lattice, x: Tensor) -> Tensor:
    """[3, X, Y, Z, B] centres of the voxels, NaN where empty."""
    X, Y, Z = lat.grid
    c = sum(x[:, i:X + i, j:Y + j, k:Z + k] for i in (0, 1) for j in (0, 1) for k in (0, 1)) / 8
    return torch.where(lat.cell_k > 0, c, torch.nan)


def _contain(lat: Lattice, x: Tensor, v: Tensor, diverged: Tensor,
             cfg: SimConfig) -> tuple[Tensor, Tensor, Tensor]:
    """Mark robots with non-finite state or runaway strain diverged, and reset them.

    A diverged robot is put back to rest and frozen, so its NaNs or huge numbers never
    reach the arithmetic of the others (they share vectorised loops, not values).
    """
    finite = torch.isfinite(x).flatten(0, 3).all(0) & torch.isfinite(v).flatten(0, 3).all(0)
    bad = ~finite
    safe_x = torch.where(finite, x, lat.rest_x)
    bad |= edge_strain(lat, safe_x) > cfg.max_strain
    diverged = diverged | bad
    x = torch.where(diverged, lat.rest_x, x)
    v = torch.where(diverged, torch.zeros_like(v), v)
    return x, v, diverged
