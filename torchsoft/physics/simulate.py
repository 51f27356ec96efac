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
from torchsoft.physics.fitness import Fitness, Trajectory, needs_contacts, needs_samples
from torchsoft.physics.fitness import resolve as resolve_fitness
from torchsoft.physics.model import Model, build_model, evaluation_steps, resolve_backend
from torchsoft.physics.robots import Robots
from torchsoft.physics.world import ground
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
             record_every: int | None = None, fitness: Fitness | None = None) -> SimResult:
    """Simulate every robot for its settle plus ``cfg.cycles`` actuation cycles.

    Args:
        robots: B robots on one grid.
        cfg: world and evaluation settings; defaults to the paper's.
        record_every: record voxel positions (and orientations or corner nodes) every
            this many steps into ``trace``.
        fitness: a function of a :class:`torchsoft.physics.fitness.Trajectory` returning
            [B] fitness, instead of ``cfg.fitness`` (physics/fitness.py).
    """
    cfg = cfg or SimConfig()
    if fitness is not None and not callable(fitness):
        raise ValueError(f"fitness: must be a function of a Trajectory, got {fitness!r}")
    if robots.synapses is not None and (not cfg.world.flat or cfg.friction != "preset"):
        raise ValueError("world, friction: the closed-loop (neural) controller's touch "
                         "sensors and floor grip assume the flat floor and its preset's "
                         "friction; use world='flat' and friction='preset' with it")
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
    score = fitness or resolve_fitness(cfg.fitness)
    parts = [_run_sorted(m, inverse, cfg, record_every, frames, score) for m, inverse in models]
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
                frames: int | None, score: Fitness) -> dict[str, Tensor]:
    """Run a sorted chunk (:func:`_sorted_model`); results come back in the input order."""
    out = _run(model, cfg, record_every, frames, score, inverse=inverse)
    return {k: v[..., inverse] for k, v in out.items()}


def _run(model: Model, cfg: SimConfig, record_every: int | None,
         frames: int | None, score: Fitness, state=None,
         inverse: Tensor | None = None) -> dict[str, Tensor]:
    """Run one chunk to the end of its longest evaluation (or of the trace), from its
    rest state (or ``state``), and score it with ``score``, which sees the robots in
    their input order (``inverse``: the model's order -> the input's)."""
    state = model.rest_state() if state is None else state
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
    sampling, contacts = needs_samples(score), needs_contacts(score)
    if sampling:
        events |= set(range(0, last + 1, cfg.sample_every))
    recorded: list[dict[str, Tensor]] = []
    times = []
    samples: list[tuple[int, Tensor, Tensor]] = []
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
        if sampling and (k % cfg.sample_every == 0 or k == last):  # and the end
            touching = (_touching(model, state, cfg) if contacts
                        else torch.full((B,), -1, dtype=torch.long, device=model.dt.device))
            samples.append((k, model.center_of_mass(state), touching))

    com_end = model.center_of_mass(state)
    dtype = model.dt.dtype
    disp = ((com_end - com_settle) / cfg.voxel_size).to(dtype)  # [3, B]
    centers = model.voxel_centers(state)  # [3, X, Y, Z, B]
    trajectory = _trajectory(model, cfg, samples, disp, com_settle, com_end, centers,
                             diverged)
    if inverse is not None:
        trajectory = trajectory.take(inverse)
    fit = score(trajectory)
    if not (isinstance(fit, torch.Tensor) and fit.shape == (B,)):
        raise ValueError(f"fitness: must return a [B] = [{B}] tensor, got "
                         f"{getattr(fit, 'shape', type(fit).__name__)}")
    fit = fit.to(device=model.dt.device, dtype=dtype)
    if inverse is not None:
        fit = fit[torch.argsort(inverse)]  # back to the model's order
    fit = torch.where(diverged, -torch.inf, torch.where(model.exists, fit, 0.0))
    disp = torch.where(diverged, torch.nan, disp)
    centers = torch.where(diverged, torch.nan, centers)
    out = {"fitness": fit, "displacement": disp, "centers": centers, "diverged": diverged,
           "dt": model.dt, "steps": model.end_steps}
    if record_every is not None:
        for key in recorded[0]:
            out[key] = torch.stack([f[key] for f in recorded])  # [F, C, *grid, B]
        out["time"] = torch.stack(times).to(dtype)  # [F, B]
    return out


def _touching(model: Model, state, cfg: SimConfig) -> Tensor:
    """[B] voxels within their rest contact radius of the ground."""
    x = model.voxel_centers(state)  # [3, X, Y, Z, B], NaN where empty
    depth = ground(cfg.world, x, torch.full_like(x[0], 0.5 * cfg.voxel_size),
                   cfg.voxel_size)[0]
    return (depth >= 0).flatten(0, 2).sum(0)  # NaN compares False


def _trajectory(model: Model, cfg: SimConfig, samples: list, disp: Tensor,
                com_settle: Tensor, com_end: Tensor, centers: Tensor,
                diverged: Tensor) -> Trajectory:
    """The chunk's Trajectory (fitness.py), robots first."""
    B, dev = model.batch_size, model.dt.device
    if samples:
        steps = torch.tensor([s[0] for s in samples], device=dev)  # [S]
        at = torch.minimum(steps[None], model.end_steps[:, None])  # [B, S]
        time = at.double() * model.dt.double()[:, None]
        com = torch.stack([s[1] for s in samples], 1).permute(2, 1, 0)  # [B, S, 3]
        touching = torch.stack([s[2] for s in samples], 1)  # [B, S]
        measured = (steps[None] >= model.settle_steps[:, None]) & (
            steps[None] <= model.end_steps[:, None])
    else:
        time = torch.zeros((B, 0), dtype=torch.float64, device=dev)
        com = torch.zeros((B, 0, 3), dtype=torch.float64, device=dev)
        touching = torch.zeros((B, 0), dtype=torch.long, device=dev)
        measured = torch.zeros((B, 0), dtype=torch.bool, device=dev)
    return Trajectory(displacement=disp.T, com_settle=com_settle.T, com_end=com_end.T,
                      time=time, com=com, touching=touching, measured=measured,
                      voxel_centers=centers.permute(4, 1, 2, 3, 0),
                      present=_present(centers),
                      voxel_size=cfg.voxel_size, diverged=diverged)


def _present(centers: Tensor) -> Tensor:
    """[B, X, Y, Z] the voxels of [3, X, Y, Z, B] centres (NaN where empty)."""
    return ~torch.isnan(centers[0]).permute(3, 0, 1, 2)
