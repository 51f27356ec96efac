"""The ground the robots stand on: a flat floor, a slope, a staircase or rough ground.

A :class:`World` is data (``SimConfig.world``); :func:`ground` answers, for voxel centres,
how deep each one's contact envelope (a sphere of radius L s / 2, as Voxelyze's floor
contact) reaches into the ground and along which unit normal the ground pushes back.
The beam model applies the floor's stiffness, damping and friction along that normal
(physics/beam/step.py; the native kernel has the same formulas, physics/beam/ground.h).

Lengths of a world are in voxel lengths L, as fitness is; angles in degrees.

* ``flat``: z = 0 (the paper's floor; the beam model keeps its own code for it, so the
  flat world is bit for bit what it always was).
* ``slope``: the floor z = x tan(angle), tilted about the y axis (gravity stays -z):
  it rises along +x for angle > 0. Exact plane distance.
* ``steps``: z = 0 up to a first riser ``start`` L in front of the robot's front face
  (each robot is moved along x so that its front face is at x = 0), then a staircase
  of treads ``run`` L deep, each ``rise`` L higher than the one before, without end. The
  ground is a union of quadrants {x >= x_k, z <= k rise}; a voxel touches the nearer of
  the one under it and the next one (treads, risers and their edges alike).
* ``rough``: bumps on a square grid of cells ``wavelength`` L wide: in cell (i, j),
  h = height u_ij b(t_x) b(t_y) with t the position within the cell in [0, 1),
  b(t) = 16 t^2 (1 - t)^2 (1 at the cell's middle, 0 with zero slope at its edges) and
  u_ij in [0.25, 1) from a hash of (i, j, seed). Distance to the tangent plane:
  (z - h) / sqrt(1 + |grad h|^2), along n = (-h_x, -h_y, 1) / sqrt(1 + |grad h|^2).

A robot starts resting on the ground: :func:`placement` lifts each one (and, on steps,
moves it along x) so that its lowest contact just touches.
"""

from __future__ import annotations

import dataclasses
import math

import torch

from torchsoft.exact import sqrt
from torchsoft.types import Tensor

WORLDS = ("flat", "slope", "steps", "rough")
MAX_ANGLE = 60.0  # degrees: steeper floors are walls
# u_ij = LOW + (1 - LOW) hash / 2^16: every cell has a bump at least a quarter as tall
LOW = 0.25
_HASH = (374761393, 668265263, 2147483629, 1274126177)  # odd multipliers of the cell hash
_MASK = 0xFFFFFFFF
SINK = 1e-6  # voxel lengths a robot starts in the ground (placement)
FAR = 1e30  # metres: the flat floor's "edge" before the first riser (finite, for the kernel)


@dataclasses.dataclass(frozen=True)
class World:
    """The ground (see the module docstring for each kind's formula).

    Attributes:
        kind: 'flat', 'slope', 'steps' or 'rough'.
        angle: slope: degrees in (-60, 60); the floor rises along +x when positive.
        rise, run: steps: each step's height and depth, voxel lengths (> 0).
        start: steps: voxel lengths from the robot's front face to the first riser (>= 0).
        height: rough: the tallest bump, voxel lengths (>= 0).
        wavelength: rough: the bumps' spacing, voxel lengths (> 0).
        seed: rough: which bump heights (an int >= 0).
    """

    kind: str = "flat"
    angle: float = 0.0
    rise: float = 1.0
    run: float = 4.0
    start: float = 1.0
    height: float = 0.5
    wavelength: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in WORLDS:
            raise ValueError(f"world.kind: must be one of {list(WORLDS)}, got {self.kind!r}")
        for name in ("angle", "rise", "run", "start", "height", "wavelength"):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not number or not math.isfinite(value):
                raise ValueError(f"world.{name}: must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not -MAX_ANGLE < self.angle < MAX_ANGLE:
            raise ValueError(f"world.angle: must be in ({-MAX_ANGLE:g}, {MAX_ANGLE:g}) degrees, "
                             f"got {self.angle!r}")
        for name in ("rise", "run", "wavelength"):
            if getattr(self, name) <= 0:
                raise ValueError(f"world.{name}: must be > 0 voxel lengths, got "
                                 f"{getattr(self, name)!r}")
        for name in ("start", "height"):
            if getattr(self, name) < 0:
                raise ValueError(f"world.{name}: must be >= 0 voxel lengths, got "
                                 f"{getattr(self, name)!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"world.seed: must be an int >= 0, got {self.seed!r}")

    @classmethod
    def of(cls, value: World | dict | str | None) -> World:
        """A World from itself, a dict of its fields (a config, a record) or a kind."""
        if value is None:
            return cls()
        if isinstance(value, World):
            return value
        if isinstance(value, str):
            return cls(kind=value)
        if isinstance(value, dict):
            unknown = sorted(set(value) - {f.name for f in dataclasses.fields(cls)})
            if unknown:
                raise ValueError(f"world.{unknown[0]}: unknown setting; allowed: "
                                 f"{', '.join(f.name for f in dataclasses.fields(cls))}")
            return cls(**value)
        raise ValueError(f"world: must be a kind ({', '.join(WORLDS)}) or a dict of World "
                         f"fields, got {value!r}")

    @property
    def flat(self) -> bool:
        return self.kind == "flat"

    def describe(self) -> str:
        """One line: the kind and the parameters it reads."""
        if self.kind == "slope":
            return f"slope of {self.angle:g} degrees"
        if self.kind == "steps":
            return (f"steps of rise {self.rise:g} L and run {self.run:g} L from "
                    f"{self.start:g} L ahead")
        if self.kind == "rough":
            return (f"rough ground: bumps up to {self.height:g} L every "
                    f"{self.wavelength:g} L (seed {self.seed})")
        return "flat floor"


def cell_heights(i: Tensor, j: Tensor, seed: int) -> Tensor:
    """u_ij in [LOW, 1): each rough cell's share of the tallest bump, from an integer hash
    of the cell's indices (int64 tensors) and the seed; the native kernel computes the
    same bits (physics/beam/ground.h)."""
    a, b, c, d = _HASH
    n = (i * a + j * b + seed * c) & _MASK
    n = ((n ^ (n >> 13)) * d) & _MASK
    n = n ^ (n >> 16)
    return LOW + (1.0 - LOW) * ((n & 0xFFFF).double() / 65536.0)


def bump(t: Tensor) -> tuple[Tensor, Tensor]:
    """b(t) = 16 t^2 (1 - t)^2 and its derivative 32 t (1 - t)(1 - 2 t)."""
    s = t * (1.0 - t)
    return 16.0 * (s * s), 32.0 * s * (1.0 - 2.0 * t)


def rough_height(world: World, x: Tensor, y: Tensor, L: float) -> tuple[Tensor, Tensor, Tensor]:
    """The rough ground's height h and slopes h_x, h_y (metres, metres per metre) at
    (x, y) in metres."""
    inv = 1.0 / (world.wavelength * L)
    gx, gy = x * inv, y * inv
    fx, fy = torch.floor(gx), torch.floor(gy)
    tx, ty = gx - fx, gy - fy
    top = world.height * L * cell_heights(fx.long(), fy.long(), world.seed).to(x.dtype)
    bx, dbx = bump(tx)
    by, dby = bump(ty)
    h = top * (bx * by)
    return h, top * (dbx * by) * inv, top * (bx * dby) * inv


def tread(world: World, x: Tensor, L: float) -> Tensor:
    """The staircase's tread under x (metres): 0 before the first riser, then 1, 2, ..."""
    return (torch.floor((x - world.start * L) / (world.run * L)) + 1.0).clamp_min(0.0)


def steps_height(world: World, x: Tensor, L: float) -> Tensor:
    """The staircase's height at x (metres): 0 before the first riser, then rise a tread."""
    return tread(world, x, L) * (world.rise * L)


def height(world: World, x: Tensor, y: Tensor, L: float) -> Tensor:
    """The ground's height z at (x, y), metres (for drawing and tests)."""
    if world.kind == "slope":
        return x * math.tan(math.radians(world.angle))
    if world.kind == "steps":
        return steps_height(world, x, L)
    if world.kind == "rough":
        return rough_height(world, x, y, L)[0]
    return torch.zeros_like(x)


def _quadrant(x: Tensor, z: Tensor, x_edge: Tensor, z_top: Tensor
              ) -> tuple[Tensor, Tensor, Tensor]:
    """Signed distance of (x, z) to the solid {x >= x_edge, z <= z_top} and the unit
    normal's x and z (y is 0): outside, to the nearest point of its face or edge; inside,
    to the nearer face."""
    dx, dz = x_edge - x, z - z_top
    px, pz = dx.clamp_min(0.0), dz.clamp_min(0.0)
    outside = (dx > 0) | (dz > 0)
    d_out = sqrt(px * px + pz * pz)
    safe = torch.where(outside, d_out, 1.0)
    wall = dx > dz  # inside: the riser is the nearer face
    d = torch.where(outside, d_out, torch.where(wall, dx, dz))
    nx = torch.where(outside, -px / safe, torch.where(wall, -1.0, 0.0))
    nz = torch.where(outside, pz / safe, torch.where(wall, 0.0, 1.0))
    return d, nx, nz


def ground(world: World, x: Tensor, radius: Tensor, L: float
           ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """How far each contact sphere reaches into the ground, and the ground's normal there.

    Args:
        x: [3, ...] centres, metres; radius: [...] their contact radii (L s / 2), metres.
    Returns:
        depth [...] (radius minus the signed distance; > 0 in contact), and the unit
        normal's components nx, ny, nz [...].
    """
    px, py, pz = x.unbind(0)
    if world.kind == "slope":
        a = math.radians(world.angle)
        s, c = math.sin(a), math.cos(a)
        d = c * pz - s * px
        return radius - d, torch.full_like(pz, -s), torch.zeros_like(pz), torch.full_like(pz, c)
    if world.kind == "steps":
        rise, run, start = world.rise * L, world.run * L, world.start * L
        k = tread(world, px, L)
        edge = start + (k - 1.0) * run
        d0, nx0, nz0 = _quadrant(px, pz, torch.where(k > 0, edge, -FAR), k * rise)
        d1, nx1, nz1 = _quadrant(px, pz, edge + run, (k + 1.0) * rise)
        nearer = d1 < d0
        return (radius - torch.where(nearer, d1, d0), torch.where(nearer, nx1, nx0),
                torch.zeros_like(pz), torch.where(nearer, nz1, nz0))
    if world.kind == "rough":
        h, hx, hy = rough_height(world, px, py, L)
        inv = 1.0 / sqrt(1.0 + hx * hx + hy * hy)
        return radius - (pz - h) * inv, -hx * inv, -hy * inv, inv
    return radius - pz, torch.zeros_like(pz), torch.zeros_like(pz), torch.ones_like(pz)


def placement(world: World, rest_x: Tensor, present: Tensor, L: float) -> Tensor:
    """[3, B] the shift that puts each robot, resting on z = 0 at ``rest_x`` ([3, ..., B]
    voxel centres, ``present`` [..., B]), on the ground: on steps, its front face to
    x = 0; then up until its lowest contact (radius L / 2) just touches, less SINK."""
    B = rest_x.shape[-1]
    shift = torch.zeros((3, B), dtype=rest_x.dtype, device=rest_x.device)
    if world.flat:
        return shift
    cells = (slice(None),) + (None,) * (rest_x.dim() - 2) + (slice(None),)
    if world.kind == "steps":
        front = torch.where(present, rest_x[0] + 0.5 * L, -math.inf).flatten(0, -2).amax(0)
        shift[0] = torch.where(torch.isfinite(front), -front, 0.0)
    x = rest_x + shift[cells]
    depth, _, _, nz = ground(world, x, torch.full_like(x[0], 0.5 * L), L)
    # lifting by dz moves a contact dz nz away from the ground (walls, nz ~ 0, do not lift)
    need = torch.where((depth > 0) & (nz > 0.1), depth / nz.clamp_min(0.1), 0.0)
    lift = torch.where(present, need, -math.inf).flatten(0, -2).amax(0)
    # and a millionth of a voxel into it, so that the lowest contact touches from the
    # first step, as on the flat floor (where its depth is exactly 0)
    shift[2] = torch.where(torch.isfinite(lift), lift.clamp_min(0.0), 0.0) - SINK * L
    return shift
