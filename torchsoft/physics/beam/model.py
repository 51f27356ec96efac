"""The beam model behind simulate.py's model interface: build, advance, read out.

simulate.py drives every model through the same small surface (see
torchsoft/physics/model.py): per-robot dt and step counts, a rest state, ``advance``
by n steps with some robots frozen, the centre of mass, voxel centres, divergence
containment and trace frames.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings

import torch

from torchsoft.physics.beam import collision, native, neural
from torchsoft.physics.beam.body import BeamBody, build_body, link_pairs, own
from torchsoft.physics.beam.neural import (
    NeuralBody,
    NeuralState,
    build_neural,
    neural_size,
    rest_neural,
)
from torchsoft.physics.beam.step import BeamState, make_step, rest_state
from torchsoft.physics.checked import run_checked
from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import Robots
from torchsoft.types import Tensor


def resolve_backend(cfg: SimConfig) -> str:
    """The backend that runs the beam model: 'auto' picks the native kernel on the CPU when
    it builds (else, with a warning once per process, the eager path)."""
    on_cpu = cfg.torch_device.type == "cpu"
    if cfg.backend == "native":
        if not on_cpu:
            raise ValueError("backend: 'native' runs on the CPU; use 'eager' or 'auto' on CUDA")
        if not native.available():
            raise ValueError("backend: 'native' needs a C++ compiler (g++) that builds "
                             f"{native.SOURCE.name}; use 'eager'")
        return "native"
    if cfg.backend == "auto" and on_cpu:
        if native.available():
            return "native"
        _warn_fallback()
    return "eager"


def actuation_lag(cfg: SimConfig) -> int:
    """Steps by which a step's size factors lag its time (preset.actuation_lag): VX1 sets
    them at the end of the step before (CVXS_Voxel::EulerStep), from that step's start
    time; VX2 at the step."""
    return cfg.preset.actuation_lag


@functools.lru_cache(maxsize=1)
def _warn_fallback() -> None:
    warnings.warn("backend 'auto': the beam model's native CPU kernel did not build (no g++, "
                  "or a compile error); running the eager tensor path instead. Set "
                  "backend='native' to see the error.", RuntimeWarning, stacklevel=3)


class BeamModel:
    """B robots as rigid voxels joined by beams (one chunk of a batch)."""

    name = "beam"

    def __init__(self, body: BeamBody, cfg: SimConfig,
                 pairs: collision.CollisionPairs | None, backend: str = "eager",
                 neural: NeuralBody | None = None) -> None:
        self.body = body
        self.neural = neural  # the closed-loop controller's fields; None for phase offsets
        self.cfg = cfg
        self.pairs = pairs
        self.backend = backend
        self._step = make_step(body, cfg)
        self._near: collision.NearList | None = None
        self._near_x: Tensor | None = None  # the voxel centres the near list was built at
        self._margin2 = None if pairs is None else collision.near_margin(body, cfg)
        self._native: native.NativeStepper | None = None

    @staticmethod
    def build(robots: Robots, cfg: SimConfig) -> BeamModel:
        body = build_body(robots, cfg)
        backend = resolve_backend(cfg)
        pairs = None
        if cfg.self_collision:
            find = native.candidate_pairs if backend == "native" else collision.candidate_pairs
            pairs = find(robots, cfg)
        neural = None if robots.synapses is None else build_neural(robots, body)
        return BeamModel(body, cfg, pairs, backend, neural)

    # -- per-robot schedule ----------------------------------------------------------------
    @property
    def batch_size(self) -> int:
        return self.body.batch_size

    @property
    def dt(self) -> Tensor:
        return self.body.dt

    @property
    def end_steps(self) -> Tensor:
        return self.body.end_steps

    @property
    def settle_steps(self) -> Tensor:
        return self.body.settle_steps

    @property
    def exists(self) -> Tensor:
        return self.body.exists

    # -- dynamics --------------------------------------------------------------------------
    def rest_state(self) -> BeamState:
        state = rest_state(self.body)
        if self.neural is None:
            return state
        return dataclasses.replace(state, neural=rest_neural(self.neural))

    def advance(self, state: BeamState, frozen: Tensor, k0: int, n: int) -> BeamState:
        """Advance from step k0 by n steps; frozen robots ([B] bool) do not move."""
        if self.backend == "native":
            return self._stepper().advance(state, frozen, k0, n)
        body, cfg = self.body, self.cfg
        dt64, f64 = body.dt.double(), body.frequency.double()
        lag = actuation_lag(cfg)
        for k in range(k0, k0 + n):
            t = (k - lag) * dt64  # the time the step's size factors are taken at
            running = (k < body.end_steps) & ~frozen
            angle = (2 * torch.pi) * torch.frac(f64 * t)
            actuating = (t >= cfg.settle_time - 1e-12).to(body.dt.dtype)
            contact = None
            if self.pairs is not None:
                if self._near is None or bool(collision.moved_off(
                        self._near_x, state.x, body.present, self._margin2).any()):
                    self._near = collision.near_list(self.pairs, state.x, cfg)
                    self._near_x = state.x.clone()
                near = self._near

                def contact(x, v, size, near=near):
                    return collision.contact_forces(near, x, v, size, cfg)

            net = state.neural
            size = None if net is None else neural_size(body, net)
            before = state.x
            state = self._step(state, torch.sin(angle).to(body.dt.dtype),
                               torch.cos(angle).to(body.dt.dtype), actuating,
                               body.dt * running, contact, size)
            if net is not None:  # the networks update after the step (physics/beam/neural.py)
                if cfg.preset.neural_floor_grip and cfg.floor:  # the floor holds what it touches
                    x, v = neural.floor_grip(body, before, state.x, state.v, size,
                                             cfg.voxel_size)
                    state = dataclasses.replace(state, x=x, v=v)
                state = self._after_step(state, net, k * dt64, running, size)
        return state

    def run(self, state: BeamState, diverged: Tensor, k0: int, n: int
            ) -> tuple[BeamState, Tensor]:
        """Advance from step k0 by n steps, the diverged robots ([B] bool) frozen, checking
        for divergence (``contain``'s test) every cfg.check_every steps and resetting and
        freezing the robots that fail. The native kernel checks inside its calls, each
        robot also at its last step (its state stays so after: the same robots fail as at
        a later check), so that a call spans the whole evaluation."""
        if self.backend != "native":
            return run_checked(self, state, diverged, k0, n, self.cfg.check_every)
        state, halted = self._stepper().run(state, diverged, k0, n,
                                            check_every=self.cfg.check_every,
                                            max_strain=self.cfg.max_strain)
        if bool((halted & ~diverged).any()):
            state = self._reset(state, halted)
        return state, halted

    def _stepper(self) -> native.NativeStepper:
        """The native kernel's stepper, built once per chunk (it packs the candidate pairs)."""
        if self._native is None:
            self._native = native.NativeStepper(self.body, self.cfg, self.pairs,
                                                neural=self.neural)
        return self._native

    def _after_step(self, state: BeamState, net: NeuralState, t: Tensor, running: Tensor,
                    size: Tensor) -> BeamState:
        """The networks' update after the step starting at t ([B] s), then, under VX1, the
        settle's equilibrium mode (preset.neural_settle_equilibrium; physics/beam/neural.py)."""
        net = self._network(net, t, running, state.x, size)
        settling = running & (t < self.cfg.settle_time)
        if not (self.cfg.preset.neural_settle_equilibrium and bool(settling.any())):
            return dataclasses.replace(state, neural=net)
        halves = neural.voxel_halves(self.cfg.voxel_size, self.cfg.density)
        net, v, w = neural.settle_equilibrium(net, state.v, state.w, settling, *halves)
        return dataclasses.replace(state, v=v, w=w, neural=net)

    def _network(self, net: NeuralState, t: Tensor, running: Tensor, x: Tensor,
                 size: Tensor) -> NeuralState:
        """The networks after the step starting at t ([B] s), updated where due."""
        now = neural.due(self.neural, net, t, running)
        if not bool(now.any()):
            return net
        angle = (2 * torch.pi) * torch.frac(self.body.frequency.double() * t)
        return neural.update(self.neural, self.body, net, now, t, angle, x, size,
                             self.cfg.voxel_size, self.cfg.floor)

    # -- read-out --------------------------------------------------------------------------
    def center_of_mass(self, state: BeamState) -> Tensor:
        """[3, B] mean voxel centre (equal voxel masses), float64, with a sequential sum so
        that a robot's result is bit-identical whatever else is in the batch."""
        present = own(self.body.present, self.body.grid).flatten(0, 2).double()  # [N, B]
        x = own(state.x, self.body.grid).flatten(1, 3).double()  # [3, N, B]
        count = present.cumsum(0)[-1].clamp_min(1.0)
        return (x * present).cumsum(1)[:, -1] / count

    def voxel_centers(self, state: BeamState) -> Tensor:
        """[3, X, Y, Z, B] voxel centres, NaN where empty."""
        grid = self.body.grid
        return torch.where(own(self.body.present, grid), own(state.x, grid), torch.nan)

    def max_strain(self, x: Tensor) -> Tensor:
        """[B] the largest |length / L - 1| over each robot's links."""
        a, b = link_pairs(x, self.body.grid)
        d = b - a
        strain = ((d * d).sum(0).sqrt() / self.cfg.voxel_size - 1).abs()
        strain = torch.where(self.body.link_mask, strain, 0.0)
        return strain.flatten(0, 3).amax(0)

    def contain(self, state: BeamState, diverged: Tensor) -> tuple[BeamState, Tensor]:
        """Mark robots with non-finite state or runaway strain diverged; reset and freeze them."""
        # a robot's sum is finite iff all its entries are (NaN and inf propagate), short of
        # the sum overflowing, which takes entries ~1e34: diverged by any measure; a sum
        # per tensor is ~15x cheaper than an elementwise isfinite
        total = sum(t.flatten(0, -2).sum(0) for t in (state.x, state.v, state.q, state.w))
        finite = torch.isfinite(total)
        safe_x = torch.where(finite, state.x, self.body.rest_x)
        bad = ~finite | (self.max_strain(safe_x) > self.cfg.max_strain)
        if not bool((bad & ~diverged).any()):  # nothing new: the frozen ones are at rest
            return state, diverged
        diverged = diverged | bad
        return self._reset(state, diverged), diverged

    def _reset(self, state: BeamState, diverged: Tensor) -> BeamState:
        """The diverged robots ([B] bool) back at rest."""
        rest = self.rest_state()

        def reset(now, initial):
            return torch.where(diverged, initial, now)

        history = dataclasses.replace(
            state.history, **{f.name: reset(getattr(state.history, f.name),
                                            getattr(rest.history, f.name))
                              for f in dataclasses.fields(state.history)})
        net = None if state.neural is None else state.neural.reset(diverged, rest.neural)
        return BeamState(x=reset(state.x, rest.x), v=reset(state.v, rest.v),
                         q=reset(state.q, rest.q), w=reset(state.w, rest.w),
                         static=reset(state.static, rest.static), history=history,
                         neural=net)

    def frame(self, state: BeamState) -> dict[str, Tensor]:
        """One trace frame: voxel centres [3, X, Y, Z, B] and orientations [4, X, Y, Z, B]."""
        grid = self.body.grid
        frame = {"positions": own(state.x, grid).clone(),
                 "orientations": own(state.q, grid).clone()}
        if state.neural is not None:  # the networks' outputs and touch sensors, [X, Y, Z, B]
            frame["outputs"] = own(state.neural.output, grid)[None].clone()
            frame["touch"] = own(state.neural.touch, grid)[None].clone()
        return frame
