"""Evaluate a batch of robots: settle, actuate, and measure how far each one walks.

Each robot runs with its own time step and its own duration (settle_time + cycles/f),
so its result does not depend on what else is in the batch: the batch steps in
lockstep, and a robot whose evaluation is over (or that diverged) is frozen with a
zero time step. ``cfg.model`` picks the physics ('beam', the default, or 'lattice'; see
physics/model.py); this module is the same for both. Between events (the settle's end,
divergence checks, trace frames) the model advances the state; the events run here.
"""

from __future__ import annotations

import dataclasses
import warnings

import torch

from torchsoft.physics.config import SimConfig
from torchsoft.physics.model import Model, build_model, evaluation_steps, resolve_backend
from torchsoft.physics.robots import Robots
from torchsoft.types import Tensor


@dataclasses.dataclass(frozen=True)
class Trace:
    """Recorded frames of a simulation, every ``record_every`` steps.

    Attributes:
        time: [F, B] seconds since the start, per robot (stops at the robot's end).
        present: [B, X, Y, Z] bool, the voxels.
        positions: [F, B, X, Y, Z, 3] voxel centres, metres (meaningless where empty).
        orientations: [F, B, X, Y, Z, 4] voxel orientations (w, x, y, z), local -> world;
            the beam model's, None for the lattice (its voxels are not rigid).
        nodes: [F, B, NX, NY, NZ, 3] corner-node positions, metres; the lattice's, None
            for the beam model.
        model: the physics model that made it, 'beam' or 'lattice'.
        outputs: [F, B, X, Y, Z] float64 the voxels' network outputs (controller
            ``neural``, beam model), None otherwise.
        touch: [F, B, X, Y, Z] float64 their touch sensors at the last network update
            (+1 on the floor, -1 off it, 0 before the first update), or None.
    """

    time: Tensor
    present: Tensor
    positions: Tensor
    orientations: Tensor | None = None
    nodes: Tensor | None = None
    model: str = "beam"
    outputs: Tensor | None = None
    touch: Tensor | None = None

    def voxel_centers(self) -> Tensor:
        """[F, B, X, Y, Z, 3] voxel centres, NaN where empty."""
        return torch.where(self.present[None, ..., None], self.positions, torch.nan)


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
        record_every: record voxel positions (and orientations or corner nodes) every
            this many steps into ``trace``.
    """
    cfg = cfg or SimConfig()
    if not isinstance(robots, Robots):
        raise ValueError(f"robots: expected ts.Robots, got {type(robots).__name__}")
    if record_every is not None and not (isinstance(record_every, int) and record_every >= 1):
        raise ValueError(f"record_every: must be an int >= 1 or None, got {record_every!r}")
    empty = torch.nonzero(~robots.present.flatten(1).any(1)).flatten().tolist()
    if empty:  # nothing to move: fitness 0, which says nothing about a robot
        warnings.warn(f"robots: {len(empty)} without voxels (index "
                      f"{', '.join(map(str, empty[:10]))}{', ...' if len(empty) > 10 else ''}); "
                      "their fitness 0 means nothing, and save_vxa refuses them", stacklevel=2)
    robots = robots.to(cfg.torch_device)
    B = robots.batch_size
    resolve_backend(cfg)  # bad backend choices fail before any work
    models = (_sorted_model(robots[i:i + cfg.chunk_size], cfg)
              for i in range(0, B, cfg.chunk_size))  # built one chunk at a time
    frames = None
    if record_every is not None:  # every chunk's trace needs the longest robot's frames
        models = list(models)
        frames = max(int(m.end_steps.max()) for m, _ in models) // record_every + 1
    parts = [_run_sorted(m, inverse, cfg, record_every, frames) for m, inverse in models]
    out = {k: torch.cat([p[k] for p in parts], -1) for k in parts[0]}
    trace = None
    if record_every is not None:
        def frames_of(key: str) -> Tensor | None:
            if key not in out:
                return None
            f = out[key]  # [F, C, *grid, B]
            return f.permute(0, f.dim() - 1, *range(2, f.dim() - 1), 1)

        trace = Trace(time=out["time"], present=robots.present,
                      positions=frames_of("positions"), orientations=frames_of("orientations"),
                      nodes=frames_of("nodes"), model=cfg.model,
                      outputs=_scalar_frames(frames_of("outputs")),
                      touch=_scalar_frames(frames_of("touch")))
    return SimResult(
        fitness=out["fitness"],
        displacement=out["displacement"].T,
        voxel_centers=out["centers"].permute(4, 1, 2, 3, 0),
        diverged=out["diverged"],
        dt=out["dt"],
        steps=out["steps"],
        trace=trace,
    )


def _scalar_frames(frames: Tensor | None) -> Tensor | None:
    """[F, B, X, Y, Z, 1] -> [F, B, X, Y, Z] (a per-voxel scalar's frames)."""
    return None if frames is None else frames[..., 0]


def _sorted_model(robots: Robots, cfg: SimConfig) -> tuple[Model, Tensor]:
    """A chunk's model with its robots ordered by duration, so that tiles of a fused kernel
    hold robots that finish together, and the permutation back to the input order. The
    robots are sorted before the model is built (not the model after): the beam model's
    self-collision candidates, [P, B] and the bulk of its memory at R=10, exist once."""
    order = torch.argsort(evaluation_steps(robots, cfg), stable=True)
    if bool((order == torch.arange(len(order), device=order.device)).all()):
        return build_model(robots, cfg), order
    return build_model(robots[order], cfg), torch.argsort(order)


def _run_sorted(model: Model, inverse: Tensor, cfg: SimConfig, record_every: int | None,
                frames: int | None) -> dict[str, Tensor]:
    """Run a sorted chunk (:func:`_sorted_model`); results come back in the input order."""
    out = _run(model, cfg, record_every, frames)
    return {k: v[..., inverse] for k, v in out.items()}


def _run(model: Model, cfg: SimConfig, record_every: int | None,
         frames: int | None) -> dict[str, Tensor]:
    """Run one chunk to the end of its longest evaluation (or of the trace)."""
    state = model.rest_state()
    B = model.batch_size
    diverged = torch.zeros(B, dtype=torch.bool, device=model.dt.device)
    com_settle = model.center_of_mass(state)
    settle_marks = set(model.settle_steps.tolist())
    last = int(model.end_steps.max()) if B else 0
    if record_every is not None:
        last = max(last, (frames - 1) * record_every)
    events = settle_marks | {last}  # (the divergence checks run inside model.run)
    if record_every is not None:
        events |= set(range(0, last + 1, record_every))
    recorded: list[dict[str, Tensor]] = []
    times = []
    k = 0
    for event in sorted(e for e in events if 0 <= e <= last):
        state, diverged = model.run(state, diverged, k, event - k)
        k = event
        if k == last and k % cfg.check_every != 0:  # (run checked at multiples)
            state, diverged = model.contain(state, diverged)
        if k in settle_marks:
            com_settle = torch.where(model.settle_steps == k, model.center_of_mass(state),
                                     com_settle)
        if record_every is not None and k % record_every == 0 and len(recorded) < frames:
            recorded.append(model.frame(state))
            times.append(torch.clamp(model.end_steps, max=k).double() * model.dt.double())

    com_end = model.center_of_mass(state)
    dtype = model.dt.dtype
    disp = ((com_end - com_settle) / cfg.voxel_size).to(dtype)  # [3, B]
    fit = torch.sqrt(disp[0] * disp[0] + disp[1] * disp[1]) if cfg.fitness == "xy" else disp[0]
    fit = torch.where(diverged, -torch.inf, torch.where(model.exists, fit, 0.0))
    disp = torch.where(diverged, torch.nan, disp)
    centers = torch.where(diverged, torch.nan, model.voxel_centers(state))
    out = {"fitness": fit, "displacement": disp, "centers": centers, "diverged": diverged,
           "dt": model.dt, "steps": model.end_steps}
    if record_every is not None:
        for key in recorded[0]:
            out[key] = torch.stack([f[key] for f in recorded])  # [F, C, *grid, B]
        out["time"] = torch.stack(times).to(dtype)  # [F, B]
    return out
