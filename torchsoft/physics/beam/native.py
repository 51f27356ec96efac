"""The beam model's fused CPU kernel (native_step.cpp), called via ctypes tile by tile
(the build and the tiles: physics/cpu_kernel.py).

The kernel advances the whole BeamState in place, self-collision included: each robot's
near list lives here between calls (as candidate slots, [P, B] int32, and a count per
robot, and the voxel centres it was built at) and is rebuilt inside the kernel for a robot
whose voxels have moved past collision.near_margin, as the eager path does.
"""

from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

import torch

from torchsoft.physics import cpu_kernel
from torchsoft.physics.beam import collision, volume
from torchsoft.physics.beam.body import BeamBody
from torchsoft.physics.beam.links import LinkTerms
from torchsoft.physics.beam.neural import NeuralBody, NeuralState, voxel_halves
from torchsoft.physics.beam.step import BeamState
from torchsoft.physics.config import WATCH_RADIUS, SimConfig
from torchsoft.physics.preset import FLOOR_FRICTIONS
from torchsoft.physics.robots import Robots

SOURCE = Path(__file__).with_name("native_step.cpp")
NEURAL = True  # the kernel runs the closed-loop controller too (neural_step.h)


PROFILE_ENV = "TORCHSOFT_PROFILE"  # =1: build the kernel with its stage timers
# the timers, in order: the step's stages, then a call's copies of its tile in and out, then
# the volumetric stress's per-voxel terms (timed between the clock and the links)
STAGES = ("clock", "links", "near_lists", "contacts", "voxels", "tile_copies", "volume")


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The compiled kernel, or None when no C++ compiler is available or it fails to build.
    With TORCHSOFT_PROFILE=1 in the environment it is the build with stage timers
    (``stage_seconds``; scripts/profile_beam.py)."""
    profile = os.environ.get(PROFILE_ENV) == "1"
    lib = cpu_kernel.load_steps(SOURCE, "torchsoft_beam_steps",
                                ("TORCHSOFT_PROFILE",) if profile else ())
    if lib is None:
        return None
    if profile:
        lib.torchsoft_beam_stage_ns.argtypes = [ctypes.c_void_p]
        lib.torchsoft_beam_stage_ns.restype = None
    fn = lib.torchsoft_beam_candidates
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64,
                   ctypes.c_int64, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p,
                   ctypes.c_void_p]
    fn.restype = None
    fn = lib.torchsoft_beam_candidate_runs
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64,
                   ctypes.c_int64, ctypes.c_void_p]
    fn.restype = None
    return lib


def available() -> bool:
    return library() is not None


def stage_seconds() -> dict[str, float] | None:
    """Thread-seconds spent in each of the kernel's STAGES since the last call (summed over
    the threads), or None unless the kernel was built with its timers (TORCHSOFT_PROFILE)."""
    lib = library()
    if lib is None or not hasattr(lib, "torchsoft_beam_stage_ns"):
        return None
    out = (ctypes.c_double * len(STAGES))()
    lib.torchsoft_beam_stage_ns(out)
    return {name: out[i] * 1e-9 for i, name in enumerate(STAGES)}


# A robot's far list holds the candidates within WATCH_RADIUS + FAR_MARGIN voxel lengths
# when it was made, and is remade once its voxels' displacement box has a diagonal of
# 0.98 FAR_MARGIN (native_step.cpp, rebuild_near).
FAR_MARGIN = 3.0
# preset.floor_friction as the kernel's kFriction* (0 is no floor)
FRICTIONS = {name: i + 1 for i, name in enumerate(FLOOR_FRICTIONS)}
PAIR_TERMS_ROBOTS = 32  # robots per pair_terms call in candidate_pairs (its temporaries)


def candidate_pairs(robots: Robots, cfg: SimConfig) -> collision.CollisionPairs:
    """collision.candidate_pairs by a breadth-first search per surface voxel in C++ (the
    same pairs in the same order; the tensor version's [N, N] reach sets cost seconds per
    batch at R=10)."""
    lib = library()
    material = robots.material.cpu().permute(1, 2, 3, 0)  # [X, Y, Z, B]
    X, Y, Z, B = material.shape
    present = (material > 0).to(torch.uint8).contiguous()
    dims = (ctypes.c_int64 * 4)(X, Y, Z, B)
    fn = lib.torchsoft_beam_candidates
    depth = cfg.preset.link_exclusion_depth
    counts = torch.zeros(B, dtype=torch.int64)
    # robots split evenly over the threads (ctypes drops the GIL)
    spans = cpu_kernel.balanced([None] * B, torch.get_num_threads())
    cpu_kernel.parallel(lambda lo, hi: fn(dims, present.data_ptr(), lo, hi, depth, 0,
                                          counts.data_ptr(), None, None), spans)
    P = int(counts.max()) if B else 0
    first = torch.zeros((B, P), dtype=torch.int32)
    second = torch.zeros((B, P), dtype=torch.int32)
    cpu_kernel.parallel(lambda lo, hi: fn(dims, present.data_ptr(), lo, hi, depth, P, None,
                                          first.data_ptr(), second.data_ptr()), spans)
    valid = torch.arange(P).view(1, P) < counts.view(B, 1)  # [B, P]
    # These arrays are the bulk of a batch's memory at R=10 (10^5 candidates per robot):
    # they stay robot-major, the cells int32, as the kernel takes them without a copy, and
    # are handed out as [P, B] views; pair_terms (whose gathers need int64 cells) runs on
    # a few robots at a time.
    k = torch.empty((B, P), dtype=cfg.torch_dtype)
    c = torch.empty((B, P), dtype=cfg.torch_dtype)
    for lo in range(0, B, PAIR_TERMS_ROBOTS):
        hi = min(lo + PAIR_TERMS_ROBOTS, B)
        part = collision.pair_terms(robots[lo:hi], cfg, first[lo:hi].T.long(),
                                    second[lo:hi].T.long(), valid[lo:hi].T)
        k[lo:hi] = part.stiffness.T
        c[lo:hi] = part.damping.T
    return collision.CollisionPairs(first=first.T, second=second.T, valid=valid.T,
                                    stiffness=k.T, damping=c.T)


class NativeStepper:
    """Advances a chunk's BeamState in place, many steps per call, tile by tile."""

    def __init__(self, body: BeamBody, cfg: SimConfig,
                 pairs: collision.CollisionPairs | None, tile: int = 16,
                 neural: NeuralBody | None = None):
        lib = library()
        if lib is None:
            raise RuntimeError("backend: 'native' needs a C++ compiler (g++); use 'eager'")
        dtype = body.rest_x.dtype
        self._fn = (lib.torchsoft_beam_steps_f64 if dtype == torch.float64
                    else lib.torchsoft_beam_steps_f32)
        X, Y, Z = body.grid
        B = body.batch_size
        collide = pairs is not None and pairs.first.shape[0] > 0
        if collide:
            P = pairs.first.shape[0]
            cand = [pairs.stiffness.T.to(dtype), pairs.damping.T.to(dtype)]  # [B, P]
            # robot-major for the near-list rebuilds (valid entries come first); no copies
            # of native.candidate_pairs' arrays, which are robot-major already
            by_robot = [pairs.first.T.int(), pairs.second.T.int(), pairs.valid.sum(0).int()]
        else:
            P = 0
            empty = torch.zeros((0, B), dtype=torch.int32)
            cand = [empty.T.to(dtype), empty.T.to(dtype)]
            by_robot = [empty.T, empty.T, torch.zeros(B, dtype=torch.int32)]
        self._near = torch.zeros((P, B), dtype=torch.int32)  # near list: candidate slots
        self._count = torch.zeros(B, dtype=torch.int32)
        self._near_x = torch.zeros_like(body.rest_x)  # [3, X+1, Y+1, Z+1, B]
        self._margin2 = (collision.near_margin(body, cfg).contiguous() if collide
                         else torch.zeros(B, dtype=dtype))
        self._reach = (collision.contact_reach(body, cfg).to(dtype).contiguous() if collide
                       else torch.zeros(B, dtype=dtype))
        self._fresh = True  # the first call builds the near list at its first step
        self._keep = [t.contiguous() for t in (
            body.link_E, body.link_sqrt_E, body.damping_rate, body.global_c, body.global_c_rot,
            body.floor_k, body.floor_c, body.actuation, body.sin_phase, body.cos_phase,
            body.movable, body.present.to(torch.uint8), *cand,
            body.dt.double(), body.frequency.double(), body.end_steps.long())]
        self._volume = [body.strain_share.contiguous(), body.tension.to(dtype).contiguous()]
        self._by_robot = [t.contiguous() for t in by_robot]
        # where each robot's runs of candidates with one first voxel start (the far-list
        # scans' bounds): [B, cells + 1]
        cells = (X + 1) * (Y + 1) * (Z + 1)
        runs = torch.zeros((B, cells + 1), dtype=torch.int32)
        if collide:
            first, _, count = self._by_robot
            lib.torchsoft_beam_candidate_runs(first.data_ptr(), count.data_ptr(), B, P, cells,
                                              runs.data_ptr())
        self._by_robot.append(runs)
        self._neural = None if neural is None else [t.contiguous() for t in (
            neural.synapses, neural.bonds, neural.bond_count, neural.interval)]
        self._dims = (ctypes.c_int64 * 5)(X, Y, Z, B, P)
        L = cfg.voxel_size
        m = cfg.density * L**3
        t = LinkTerms.of(L, cfg.poisson_ratio)
        preset = cfg.preset
        self._scal = [cfg.settle_time, L, *cfg.gravity, cfg.static_friction,
                      cfg.kinetic_friction, m, m * L * L / 6.0, t.area, t.a2, t.b2, t.b3,
                      t.sq_a1, t.sq_a2, t.sq_b2, t.sq_b3,
                      (WATCH_RADIUS * L) ** 2, ((WATCH_RADIUS + FAR_MARGIN) * L) ** 2,
                      (0.98 * FAR_MARGIN * L) ** 2, preset.contact_envelope * L,
                      1.0 if cfg.floor else 0.0, 1.0 if collide else 0.0,
                      0.0 if volume.poisson_ratio(cfg) is None else 1.0, cfg.poisson_ratio,
                      t.e_hat, float(preset.actuation_lag), float(preset.strain_over_length),
                      float(FRICTIONS[preset.floor_friction]),
                      float(preset.rotation == "first_order"),
                      preset.spin_decay / (m * L * L / 6.0), float(preset.neural_floor_grip),
                      float(preset.neural_settle_equilibrium),
                      0.0 if neural is None else 1.0,
                      *voxel_halves(cfg.voxel_size, cfg.density)]
        self._tiles = cpu_kernel.Tiles(body.end_steps.long().tolist(), tile)

    def advance(self, state: BeamState, frozen: torch.Tensor, k0: int, n: int) -> BeamState:
        """The state n steps after step k0 (its tensors are advanced in place)."""
        return self.run(state, frozen, k0, n, check_every=0)[0]

    def run(self, state: BeamState, frozen: torch.Tensor, k0: int, n: int, *,
            check_every: int, max_strain: float = 0.0) -> tuple[BeamState, torch.Tensor]:
        """The state n steps after step k0 (its tensors are advanced in place), and [B] bool
        the robots frozen then: those given, and those the kernel's divergence checks
        halted (with check_every > 0: every check_every steps and at each robot's last step,
        a non-finite state or a link strain past max_strain, as BeamModel.contain tests).
        A halted robot keeps the state it failed in; the caller resets it."""
        h = state.history
        s = [t.contiguous() for t in (state.x, state.v, state.q, state.w)]
        static = state.static.contiguous()
        hist = [t.contiguous() for t in (h.extension, h.rot_a, h.rot_b, h.voxel_strain)]
        net = None
        if self._neural is not None:
            n_ = state.neural
            net = NeuralState(*(t.contiguous() for t in (
                n_.hidden1, n_.hidden2, n_.output, n_.touch, n_.last_update, n_.energy)))
        out = BeamState(x=s[0], v=s[1], q=s[2], w=s[3], static=static,
                        history=type(h)(extension=hist[0], rot_a=hist[1], rot_b=hist[2],
                                        voxel_strain=hist[3]), neural=net)
        frozen_u8 = frozen.to(torch.uint8, copy=True).contiguous()  # the kernel writes to it
        if n <= 0:
            return out, frozen_u8.bool()
        tensors = [*s, static, *hist[:3], self._near, self._count, self._near_x, *self._keep,
                   frozen_u8, self._margin2, *self._by_robot, hist[3], *self._volume,
                   self._reach]
        if net is not None:
            tensors += [net.hidden1, net.hidden2, net.output, net.touch, net.last_update,
                        *self._neural, net.energy]
        ptrs = (ctypes.c_void_p * (len(tensors) + 10 * (net is None)))(
            *[t.data_ptr() for t in tensors])  # null network pointers for phase robots
        scal = (ctypes.c_double * (len(self._scal) + 3))(
            *self._scal, float(check_every), max_strain, 1.0 if self._fresh else 0.0)
        self._fresh = False

        def call(b0: int, nb: int, k: int, steps: int) -> None:
            self._fn(self._dims, ptrs, scal, k, steps, b0, nb)

        self._tiles.run(call, k0, n)
        return out, frozen_u8.bool()
