"""Simulation settings. Defaults are the paper's VoxCad settings (the physics, docs/physics.md)."""

from __future__ import annotations

import dataclasses
import json
import math

import torch

from torchsoft.physics.fitness import resolve as resolve_fitness
from torchsoft.physics.preset import FLOOR_FRICTIONS, PRESETS, Preset
from torchsoft.physics.robots import resolve_device
from torchsoft.physics.world import World

_DTYPES = {"float32": torch.float32, "float64": torch.float64}
BACKENDS = ("auto", "eager", "native", "triton")
MODELS = ("beam", "lattice")
# Which Voxelyze the beam model follows (docs/physics.md; its behaviours: preset.py): 'vx1',
# voxcad-code-2014, the simulator the paper's numbers came from; 'vx2', the Voxelyze library
# (Hiller & Lipson 2014).
VOXELYZES = tuple(PRESETS)
# The beam model's self-collision lists (beam/collision.py): the watch radius in voxel
# lengths (2 * bounding radius 0.75 + watch distance 1.0), and a size factor's swing
# relative to |a|: at most 1 (a sin(2 pi (f t + phase)), or a tanh output), with room for
# the rounding of sin_phase cos + cos_phase sin.
WATCH_RADIUS = 2.5
SWING = 1.0 + 1e-6
# The backends each model has; 'auto' picks the fastest that works on the device.
MODEL_BACKENDS = {"beam": ("auto", "eager", "native"), "lattice": BACKENDS}
# What a record of SimConfig fields (a robot file's "sim", a run's checkpoint) made before a
# field existed ran with: its value then, not today's default.
UNRECORDED = {"model": "lattice", "volumetric": False, "voxelyze": "vx2",
              "world": dataclasses.asdict(World()), "friction": "preset", "sample_every": 10}
# SimConfig.friction: the preset's floor friction, or one named (preset.FLOOR_FRICTIONS)
FRICTIONS = ("preset", *FLOOR_FRICTIONS)


def recorded_settings(sim: dict) -> dict:
    """A stored record of SimConfig fields with the fields it predates filled in as they
    were (UNRECORDED), so that it re-creates the physics it was made with."""
    return {**UNRECORDED, **sim}


def max_amplitude(preset: Preset) -> float:
    """The amplitude below which every self-collision contact lies within the watch radius
    (the near lists' premise): 2 envelope (1 + amplitude) < WATCH_RADIUS. About 0.667 for
    VX1's envelope of 0.75 L; 1 (every allowed amplitude) for VX2's 0.625 L."""
    return (WATCH_RADIUS / (2 * preset.contact_envelope) - 1) / SWING


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: must be a finite number >= 0, got {value!r}")


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Physical world, material and evaluation settings.

    Every field may be overridden by keyword; invalid values raise ValueError naming
    the field and the allowed range.

    Attributes:
        model: 'beam' (the default: Voxelyze's rigid voxels joined by beam elements, the
            paper's physics; docs/beam.md) or 'lattice' (the 8-corner-node spring
            lattice; docs/physics.md).
        voxelyze: which Voxelyze the beam model follows. 'vx1' (the default): the paper's
            own simulator, voxcad-code-2014: time step from E L / m (no E_hat), axial
            strain over the original length, 10x rotational global damping, undamped
            self-collision at 1.5 L with E L stiffness and 3-link exclusion, VX1's floor
            friction, actuation lagging one step and a first-order orientation update.
            'vx2': the Voxelyze library (SimConfig.voxelyze2() also turns on its
            volumetric stress). docs/physics.md lists every difference.
        voxel_size: voxel edge L in metres.
        youngs_modulus: E of passive tissue and muscle, Pa.
        hard_modulus: E of the optional hard material, Pa.
        density: kg/m^3 (1e6 makes a 1 cm voxel weigh 1 kg).
        gravity: 3-vector, m/s^2.
        floor: whether the ground exists (without it robots fall freely).
        world: the ground (physics/world.py): 'flat' (z = 0, the paper's), 'slope',
            'steps' or 'rough', as a World, a dict of its fields or a kind.
        friction: the floor friction rule: 'preset' (the Voxelyze preset's: VX1's or VX2's),
            or 'vx1', 'vx2', 'stick_slip' (Coulomb with a memory of static contact, which
            holds a block on a slope; preset.py). Along the ground's normal on any world.
        static_friction, kinetic_friction: Coulomb coefficients mu_s >= mu_d >= 0.
        internal_damping, global_damping, floor_damping: damping ratios zeta in
            Voxelyze's sense (see docs/physics.md).
        poisson_ratio: nu of every material, in [0, 0.5).
        volumetric: the beam model's Poisson (volume) effects, as Voxelyze has them
            whenever nu != 0 (with nu = 0 it changes nothing): a link's axial stress
            E_hat ((1 - nu) eps + nu S) from the transverse strains S of its voxels, over
            their Poisson-shrunk cross-section (docs/beam.md). False (the default, as
            VX1, whose VXA files have no VolumeEffectsEnabled): E eps over L^2. Robot
            files and runs that do not record this field were made without it
            (UNRECORDED).
        self_collision: contacts between a robot's own voxels (beam model).
        dt_fraction: the time step as a fraction in (0, 1] of the explicit stability limit.
        dt: a fixed time step in seconds for every robot, overriding dt_fraction.
        settle_time: seconds without actuation before fitness is measured.
        cycles: actuation cycles after the settle, at each robot's own frequency.
        amplitude: muscle linear size change, s(t) = 1 + amplitude*sin(...).
        fitness: what the evaluation measures (physics/fitness.py): 'xy' (the planar
            distance of the centre of mass, the paper's), 'x' (its signed +x distance),
            'lift' (its highest rise: jumping), 'climb' (the height it gains), all in
            voxel lengths from the settle's end; or 'module:function', a Python function
            of a fitness.Trajectory returning [B].
        sample_every: steps between the trajectory's samples, for fitness functions
            that read them ('lift', custom ones).
        max_strain: an edge strained beyond this marks the robot diverged.
        check_every: steps between divergence checks (a robot is checked at its last
            step too).
        device: 'cpu', 'cuda' or 'cuda:N'.
        dtype: 'float32' or 'float64'.
        backend: 'eager' (tensor ops, the reference, any device), 'native' (the fused
            C++ CPU kernel), 'triton' (the fused GPU kernel; on CPU only under
            TRITON_INTERPRET=1, for testing), or 'auto' (native on CPU when it builds,
            triton on CUDA when triton is installed, else eager). The beam model has
            'eager' and 'native' (on CUDA 'auto' runs its eager path).
        chunk_size: robots simulated together; larger batches are split to bound memory.
    """

    model: str = "beam"
    voxelyze: str = "vx1"
    voxel_size: float = 0.01
    youngs_modulus: float = 5e6
    hard_modulus: float = 5e8
    density: float = 1e6
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    floor: bool = True
    world: World = World()
    friction: str = "preset"
    static_friction: float = 1.0
    kinetic_friction: float = 0.5
    internal_damping: float = 1.0
    global_damping: float = 0.01
    floor_damping: float = 0.8
    poisson_ratio: float = 0.35
    volumetric: bool = False
    self_collision: bool = True
    dt_fraction: float = 0.9
    dt: float | None = None
    settle_time: float = 0.5
    cycles: float = 20.0
    amplitude: float = 0.14
    fitness: str = "xy"
    sample_every: int = 10
    max_strain: float = 2.0
    check_every: int = 256
    device: str = "cpu"
    dtype: str = "float32"
    backend: str = "auto"
    chunk_size: int = 4096

    def __post_init__(self) -> None:
        for name in ("voxel_size", "youngs_modulus", "hard_modulus", "density", "dt_fraction",
                     "max_strain"):
            _positive(name, getattr(self, name))
        if self.dt_fraction > 1:  # past the explicit limit every robot diverges
            raise ValueError(f"dt_fraction: must be in (0, 1], a fraction of the stability "
                             f"limit, got {self.dt_fraction!r}")
        for name in ("static_friction", "kinetic_friction", "internal_damping", "global_damping",
                     "floor_damping", "settle_time", "cycles"):
            _non_negative(name, getattr(self, name))
        if self.dt is not None:
            _positive("dt", self.dt)
        if self.kinetic_friction > self.static_friction:
            raise ValueError(
                f"kinetic_friction: must be <= static_friction ({self.static_friction}), "
                f"got {self.kinetic_friction}"
            )
        if not (isinstance(self.amplitude, (int, float)) and 0 <= self.amplitude < 1):
            raise ValueError(f"amplitude: must be in [0, 1), got {self.amplitude!r}")
        g = tuple(self.gravity) if isinstance(self.gravity, (list, tuple)) else None
        if g is None or len(g) != 3 or not all(isinstance(c, (int, float)) and math.isfinite(c)
                                                for c in g):
            raise ValueError(f"gravity: must be a 3-vector of finite m/s^2, got {self.gravity!r}")
        object.__setattr__(self, "gravity", tuple(float(c) for c in g))
        object.__setattr__(self, "world", World.of(self.world))
        if self.friction not in FRICTIONS:
            raise ValueError(f"friction: must be one of {list(FRICTIONS)}, got {self.friction!r}")
        if not self.world.flat and not self.floor:
            raise ValueError(f"world: {self.world.kind!r} is ground; it needs floor=True")
        if self.model == "lattice" and (not self.world.flat or self.friction != "preset"):
            raise ValueError("world, friction: the lattice model has only the flat floor and "
                             "its own friction; use model='beam' for other worlds and rules")
        resolve_fitness(self.fitness)  # a name, or an importable function
        if isinstance(self.dtype, torch.dtype):  # torch.float64 -> 'float64': records stay JSON
            object.__setattr__(self, "dtype", str(self.dtype).removeprefix("torch."))
        if self.dtype not in _DTYPES:
            raise ValueError(f"dtype: must be one of {sorted(_DTYPES)}, got {self.dtype!r}")
        if self.model not in MODELS:
            raise ValueError(f"model: must be one of {list(MODELS)}, got {self.model!r}")
        if self.voxelyze not in VOXELYZES:
            raise ValueError(f"voxelyze: must be one of {list(VOXELYZES)}, got {self.voxelyze!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: must be one of {list(BACKENDS)}, got {self.backend!r}")
        if self.backend not in MODEL_BACKENDS[self.model]:
            having = [m for m in MODELS if self.backend in MODEL_BACKENDS[m]]
            raise ValueError(
                f"backend: {self.backend!r} does not exist for model={self.model!r} (it has "
                f"{list(MODEL_BACKENDS[self.model])}); {self.backend!r} exists for "
                f"model={having[0]!r}")
        if not (isinstance(self.poisson_ratio, (int, float)) and 0 <= self.poisson_ratio < 0.5):
            raise ValueError(f"poisson_ratio: must be in [0, 0.5), got {self.poisson_ratio!r}")
        for name in ("volumetric", "self_collision"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be True or False, got {getattr(self, name)!r}")
        if self.volumetric and not self.preset.volumetric_stress and self.model == "beam":
            raise ValueError("volumetric: True is the Voxelyze library's stress (voxelyze='vx2'); "
                             "VX1's volume effects are not modelled. Use "
                             "SimConfig.voxelyze2() or volumetric=False")
        if self.self_collision and self.model == "beam":
            top = max_amplitude(self.preset)
            if self.amplitude >= top:
                raise ValueError(
                    f"amplitude: with self_collision=True it must be below {top:.3f} under "
                    f"{self.voxelyze.upper()} physics (a muscle's contact envelope at size "
                    f"1 + amplitude would reach past the 2.5-voxel watch radius of the "
                    f"collision lists), got {self.amplitude!r}; lower it or set "
                    "self_collision=False")
        for name in ("check_every", "chunk_size", "sample_every"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}: must be an int >= 1, got {value!r}")
        resolve_device(self.device)

    @classmethod
    def voxelyze2(cls, **overrides) -> SimConfig:
        """The Voxelyze library's physics (VX2): its volumetric (Poisson) stress, E_hat time
        step, collision (1.25 L, damped, 5-link exclusion) and floor friction; any field
        may be overridden by keyword."""
        return cls(**{"voxelyze": "vx2", "volumetric": True, **overrides})

    @property
    def physics(self) -> str:
        """A short name of the physics: 'beam/vx1' (the default), 'beam/vx2' ('beam/vx2-no-
        volume' without its volumetric stress) or 'lattice'."""
        if self.model == "lattice":
            return "lattice"
        plain = self.voxelyze == "vx2" and not self.volumetric
        return f"beam/{self.voxelyze}{'-no-volume' if plain else ''}"

    @property
    def preset(self) -> Preset:
        """The named behaviours of the Voxelyze the beam model follows (preset.py), with
        ``friction`` as its floor friction when one is named."""
        preset = PRESETS[self.voxelyze]
        if self.friction == "preset":
            return preset
        return dataclasses.replace(preset, floor_friction=self.friction)

    @property
    def torch_dtype(self) -> torch.dtype:
        return _DTYPES[self.dtype]

    @property
    def torch_device(self) -> torch.device:
        return resolve_device(self.device)

    def record(self) -> dict:
        """The fields as JSON-ready values (the world as a dict, tuples as lists): what a
        run, a champion's file or a report stores, and ``SimConfig(**record)`` reads."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def replace(self, **changes) -> SimConfig:
        return dataclasses.replace(self, **changes)
