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
import math
import os
from pathlib import Path

import torch

from torchsoft.physics import cpu_kernel
from torchsoft.physics import world as wd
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
    lib = cpu_kernel.build(SOURCE, ("TORCHSOFT_PROFILE",) if profile else ())
    if lib is None:
        return None
    for dtype in ("f32", "f64"):
        fn = getattr(lib, f"torchsoft_beam_steps_{dtype}")
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64,
                       ctypes.c_int64]
        fn.restype = None
    lib.torchsoft_beam_params_layout.restype = ctypes.c_char_p
    lib.torchsoft_beam_params_size.restype = ctypes.c_int64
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
# the kernel's ground (ground.h): 0 the flat floor's own code (step.translate_vx1 and
# translate), else step.translate_ground on the world of kind wd.WORLDS[ground - 1]
FLOOR_OWN = 0


def ground_params(cfg: SimConfig) -> dict:
    """The ground's fields of the kernel's Params: which code (as step.make_step picks its
    translational update) and the world's parameters in metres, each the Python float
    physics/world.py computes (the kernel casts them to the state's type, as torch does)."""
    world, L = cfg.world, cfg.voxel_size
    own = world.flat and cfg.preset.floor_friction in ("vx1", "vx2")
    angle = math.radians(world.angle)
    return dict(ground=FLOOR_OWN if own or not cfg.floor else 1 + wd.WORLDS.index(world.kind),
                slope_sin=math.sin(angle), slope_cos=math.cos(angle), rise=world.rise * L,
                run=world.run * L, start=world.start * L, far=wd.FAR,
                bump_top=world.height * L, cell_inv=1.0 / (world.wavelength * L),
                cell_seed=world.seed & 0xFFFFFFFF)  # the cell hash reads its low 32 bits


# the closed-loop controller's arrays, null for phase robots
NETWORK_FIELDS = ("nh1", "nh2", "nout", "ntouch", "nlast", "nsyn", "nbonds", "ncount",
                  "ninterval", "nenergy")
PAIR_TERMS_ROBOTS = 32  # robots per pair_terms call in candidate_pairs (its temporaries)


_CTYPES = {"int64_t": ctypes.c_int64, "double": ctypes.c_double, "void*": ctypes.c_void_p}


@functools.lru_cache(maxsize=4)
def params_type(lib: ctypes.CDLL) -> type[ctypes.Structure]:
    """The kernel's Params as a ctypes.Structure, its fields read from the kernel's own
    layout string (native_step.cpp, TORCHSOFT_BEAM_PARAMS), so that Python and C++ name
    the same fields in the same order; its size is checked against the kernel's."""
    fields = [(name, _CTYPES[kind]) for kind, name in (
        entry.rsplit(" ", 1) for entry in lib.torchsoft_beam_params_layout().decode().split(";")
        if entry)]
    cls = type("Params", (ctypes.Structure,), {"_fields_": fields})
    if ctypes.sizeof(cls) != lib.torchsoft_beam_params_size():
        raise RuntimeError(f"the beam kernel's Params is {lib.torchsoft_beam_params_size()} "
                           f"bytes, its ctypes mirror {ctypes.sizeof(cls)}")
    return cls


def make_params(cls: type[ctypes.Structure], values: dict) -> ctypes.Structure:
    """A Params with every field set from ``values`` by name; a name missing from either
    side raises ValueError naming it (ctypes would leave a missing field zero)."""
    names = [name for name, _ in cls._fields_]
    missing, unknown = set(names) - set(values), set(values) - set(names)
    if missing or unknown:
        raise ValueError(f"beam kernel parameters: missing {sorted(missing)}, "
                         f"unknown {sorted(unknown)}")
    return cls(**{name: values[name] for name in names})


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
        # the arrays that stay for the stepper's life, by the kernel's field names
        self._fields = {name: t.contiguous() for name, t in (
            ("link_E", body.link_E), ("link_sE", body.link_sqrt_E),
            ("damp", body.damping_rate), ("gc", body.global_c), ("gcr", body.global_c_rot),
            ("fk", body.floor_k), ("fc", body.floor_c), ("amp", body.actuation),
            ("sph", body.sin_phase), ("cph", body.cos_phase), ("movable", body.movable),
            ("present", body.present.to(torch.uint8)), ("c_k", cand[0]), ("c_c", cand[1]),
            ("dt64", body.dt.double()), ("freq", body.frequency.double()),
            ("end_steps", body.end_steps.long()), ("share", body.strain_share),
            ("tension", body.tension.to(dtype)), ("cand_first", by_robot[0]),
            ("cand_second", by_robot[1]), ("cand_count", by_robot[2]))}
        # where each robot's runs of candidates with one first voxel start (the far-list
        # scans' bounds): [B, cells + 1]
        cells = (X + 1) * (Y + 1) * (Z + 1)
        runs = torch.zeros((B, cells + 1), dtype=torch.int32)
        if collide:
            first, count = self._fields["cand_first"], self._fields["cand_count"]
            lib.torchsoft_beam_candidate_runs(first.data_ptr(), count.data_ptr(), B, P, cells,
                                              runs.data_ptr())
        self._fields["cand_runs"] = runs
        self._neural = neural is not None
        if neural is not None:
            self._fields |= {name: t.contiguous() for name, t in (
                ("nsyn", neural.synapses), ("nbonds", neural.bonds),
                ("ncount", neural.bond_count), ("ninterval", neural.interval))}
        self._params = params_type(lib)
        L = cfg.voxel_size
        m = cfg.density * L**3
        inertia = m * L * L / 6.0
        t = LinkTerms.of(L, cfg.poisson_ratio)
        preset = cfg.preset
        half_m, half_i = voxel_halves(cfg.voxel_size, cfg.density)
        self._scalars = dict(
            X=X, Y=Y, Z=Z, B=B, P=P, settle=cfg.settle_time, L=L,
            gx=cfg.gravity[0], gy=cfg.gravity[1], gz=cfg.gravity[2],
            mu_s=cfg.static_friction, mu_d=cfg.kinetic_friction, m=m, inertia=inertia,
            area=t.area, a2=t.a2, b2=t.b2, b3=t.b3, sq_a1=t.sq_a1, sq_a2=t.sq_a2,
            sq_b2=t.sq_b2, sq_b3=t.sq_b3, watch2=(WATCH_RADIUS * L) ** 2,
            far2=((WATCH_RADIUS + FAR_MARGIN) * L) ** 2, moved2=(0.98 * FAR_MARGIN * L) ** 2,
            envelope=preset.contact_envelope * L, floor=int(cfg.floor), collide=int(collide),
            vol=int(volume.poisson_ratio(cfg) is not None), nu=cfg.poisson_ratio,
            e_hat=t.e_hat, actuation_lag=preset.actuation_lag,
            strain_over_length=int(preset.strain_over_length),
            friction=FRICTIONS[preset.floor_friction],
            first_order_rotation=int(preset.rotation == "first_order"),
            spin_decay=preset.spin_decay / inertia, neural_grip=int(preset.neural_floor_grip),
            neural_equilibrium=int(preset.neural_settle_equilibrium),
            neural=int(neural is not None), half_m=half_m, half_i=half_i,
            **ground_params(cfg))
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
        if self._neural:
            n_ = state.neural
            net = NeuralState(*(t.contiguous() for t in (
                n_.hidden1, n_.hidden2, n_.output, n_.touch, n_.last_update, n_.energy)))
        out = BeamState(x=s[0], v=s[1], q=s[2], w=s[3], static=static,
                        history=type(h)(extension=hist[0], rot_a=hist[1], rot_b=hist[2],
                                        voxel_strain=hist[3]), neural=net)
        frozen_u8 = frozen.to(torch.uint8, copy=True).contiguous()  # the kernel writes to it
        if n <= 0:
            return out, frozen_u8.bool()
        arrays = {**self._fields, "x": s[0], "v": s[1], "q": s[2], "w": s[3], "stat": static,
                  "ext": hist[0], "rot_a": hist[1], "rot_b": hist[2], "vs": hist[3],
                  "near": self._near, "near_count": self._count, "near_x": self._near_x,
                  "frozen": frozen_u8, "margin2": self._margin2, "reach": self._reach}
        if net is not None:
            arrays |= {"nh1": net.hidden1, "nh2": net.hidden2, "nout": net.output,
                       "ntouch": net.touch, "nlast": net.last_update, "nenergy": net.energy}
        pointers = dict.fromkeys(NETWORK_FIELDS)  # null for phase robots
        pointers |= {name: t.data_ptr() for name, t in arrays.items()}
        params = make_params(self._params, {
            **self._scalars, **pointers, "check_every": int(check_every),
            "max_strain": max_strain, "fresh": int(self._fresh)})
        self._fresh = False
        ref = ctypes.byref(params)

        def call(b0: int, nb: int, k: int, steps: int) -> None:
            self._fn(ref, k, steps, b0, nb)

        self._tiles.run(call, k0, n)
        return out, frozen_u8.bool()
