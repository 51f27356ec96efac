"""Grid -> corner-node spring lattice: masses, springs, damping and time step.

The body is an 8-corner-node lattice. Every voxel owns the 8 nodes at its corners
(shared with its neighbours) and adds 28 springs between them: 12 edges, 12 face
diagonals and 4 body diagonals, all of equal stiffness

    k_v = (38 / 288) * E_v * L,

which gives an effective Young's modulus of exactly E_v under uniaxial stress.
Springs shared by adjacent voxels are merged: a merged spring's stiffness is the sum
of its voxels' k_v, and its rest length is their k-weighted mean (exact for springs
in parallel). Each of the 13 lattice directions is one dense slice pair of the node
grid, so no gathers or scatters are needed.

Layout: the batch axis is innermost, ``[3, NX, NY, NZ, B]`` for node vectors and
``[X, Y, Z, B]`` for cell fields, so that every slice is contiguous over robots.
"""

from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn.functional as F

from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import Robots
from torchsoft.physics.schedule import actuation_fields, evaluation_schedule
from torchsoft.types import HARD, Tensor

SPRING_FACTOR = 38.0 / 288.0
SPRINGS_PER_CORNER = 7  # 3 edges, 3 face diagonals, 1 body diagonal meet at a voxel corner

# The 13 directions of the merged lattice (one of each +-d pair).
DIRECTIONS: tuple[tuple[int, int, int], ...] = (
    (1, 0, 0), (0, 1, 0), (0, 0, 1),
    (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1), (0, 1, -1),
    (1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1),
)
# Rest length of each direction's springs, in voxel lengths: 1, sqrt(2) or sqrt(3).
DIRECTION_LENGTHS: tuple[float, ...] = tuple(math.sqrt(sum(c * c for c in d)) for d in DIRECTIONS)


def _axis_slices(d: int, n: int) -> tuple[slice, slice]:
    """Node-index slices (from, to) along one axis of n nodes for offset d."""
    if d == 0:
        return slice(0, n), slice(0, n)
    if d == 1:
        return slice(0, n - 1), slice(1, n)
    return slice(1, n), slice(0, n - 1)


def spring_slices(grid: tuple[int, int, int]) -> list[tuple[tuple[slice, ...], tuple[slice, ...]]]:
    """For each direction, the (from, to) node slices over [NX, NY, NZ]."""
    nodes = tuple(g + 1 for g in grid)
    out = []
    for d in DIRECTIONS:
        pairs = [_axis_slices(da, n) for da, n in zip(d, nodes, strict=True)]
        out.append((tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)))
    return out


def pair_sum(field: Tensor, axis: int) -> Tensor:
    """Sum of the two cells either side of each node along ``axis`` (X cells -> X+1 nodes)."""
    padded = F.pad(field, _pad_spec(field.dim(), axis))
    n = field.shape[axis]
    return padded.narrow(axis, 0, n + 1) + padded.narrow(axis, 1, n + 1)


def _pad_spec(ndim: int, axis: int) -> list[int]:
    spec = [0] * (2 * ndim)
    # F.pad lists dims from the last backwards.
    k = ndim - 1 - axis
    spec[2 * k] = 1
    spec[2 * k + 1] = 1
    return spec


def corner_mean(nodes: Tensor, axis: int) -> Tensor:
    """Mean of each cell's 8 corners: node axes ``axis..axis+2`` (N+1 nodes) -> N cells."""
    n = [nodes.shape[axis + a] - 1 for a in range(3)]
    total = sum(nodes.narrow(axis, i, n[0]).narrow(axis + 1, j, n[1]).narrow(axis + 2, k, n[2])
                for i in (0, 1) for j in (0, 1) for k in (0, 1))
    return total / 8.0


def pad_cells(cell_field: Tensor) -> Tensor:
    """[X, Y, Z, B] -> [X+2, Y+2, Z+2, B] with a border of empty (zero) cells, as the fused
    kernels index it: padded cell (i, j, k) is voxel (i-1, j-1, k-1)."""
    return F.pad(cell_field, (0, 0, 1, 1, 1, 1, 1, 1))


def node_sum(cell_field: Tensor) -> Tensor:
    """[X, Y, Z, B] cell field -> [NX, NY, NZ, B], each node summing its (up to 8) cells."""
    return pair_sum(pair_sum(pair_sum(cell_field, 0), 1), 2)


def spring_sums(cell_field: Tensor) -> list[Tensor]:
    """Per direction, the sum of a cell field over the voxels that share that spring.

    An edge spring is shared by up to 4 voxels, a face diagonal by 2, a body diagonal
    by 1: the cells adjacent to the spring along every axis in which it does not move.
    Returns 13 tensors shaped like the direction's node slice.
    """
    sx, sy, sz = (pair_sum(cell_field, a) for a in range(3))
    by_zero_axes = {
        (): cell_field,
        (0,): sx, (1,): sy, (2,): sz,
        (1, 2): pair_sum(sy, 2), (0, 2): pair_sum(sx, 2), (0, 1): pair_sum(sx, 1),
    }
    return [by_zero_axes[tuple(a for a in range(3) if d[a] == 0)] for d in DIRECTIONS]


@dataclasses.dataclass(frozen=True, slots=True)
class Lattice:
    """Static per-robot quantities of a batch of B robots, batch axis innermost.

    Attributes:
        rest_x: [3, NX, NY, NZ, B] metres, node positions at rest (body on the floor).
        mass: [NX, NY, NZ, B] kg, lumped node masses (0 where no voxel touches the node).
        inv_mass: [NX, NY, NZ, B] 1/kg, 0 for empty and clamped nodes.
        movable: [NX, NY, NZ, B] 1.0 for free nodes, 0.0 for empty or clamped ones.
        cell_k: [X, Y, Z, B] N/m, each voxel's per-spring stiffness k_v.
        cell_c: [X, Y, Z, B] N s/m, each voxel's per-spring dashpot c_v.
        actuation: [X, Y, Z, B] muscle amplitude (0 for non-muscle cells).
        sin_phase, cos_phase: [X, Y, Z, B] sin and cos of 2 pi phase.
        contact_k: [NX, NY, NZ, B] N/m floor penalty stiffness (0 without floor).
        contact_c: [NX, NY, NZ, B] N s/m floor normal damping (0 without floor).
        global_c: [NX, NY, NZ, B] N s/m damping on absolute velocity.
        dt: [B] s, time step per robot.
        frequency: [B] Hz.
        settle_steps: [B] long, the step at which the settle ends.
        end_steps: [B] long, the step at which the robot's evaluation ends.
        exists: [B] bool, robots with at least one voxel.
    """

    rest_x: Tensor
    mass: Tensor
    inv_mass: Tensor
    movable: Tensor
    cell_k: Tensor
    cell_c: Tensor
    actuation: Tensor
    sin_phase: Tensor
    cos_phase: Tensor
    contact_k: Tensor
    contact_c: Tensor
    global_c: Tensor
    dt: Tensor
    frequency: Tensor
    settle_steps: Tensor
    end_steps: Tensor
    exists: Tensor

    @property
    def batch_size(self) -> int:
        return self.dt.shape[0]

    def take(self, index: Tensor) -> Lattice:
        """The robots ``index`` ([B'] long), in that order (every field's last axis)."""
        return Lattice(**{f.name: getattr(self, f.name)[..., index].contiguous()
                          for f in dataclasses.fields(self)})

    @property
    def grid(self) -> tuple[int, int, int]:
        return tuple(self.cell_k.shape[:3])  # type: ignore[return-value]


def stable_dt(cell_k: Tensor, cell_c: Tensor, mass: Tensor, contact_k: Tensor,
              damping: Tensor) -> Tensor:
    """Largest stable symplectic-Euler step per robot, from Gershgorin bounds.

    Per node, K = (2 sum_s k_s + k_floor) / m bounds omega^2 and
    C = (2 sum_s c_s + c_global + c_floor) / m bounds 2 zeta omega. A damped oscillator
    under symplectic Euler is stable for h <= 4 / (C + sqrt(C^2 + 4K)).

    Returns [B] seconds (inf for a robot without nodes).
    """
    ksum = SPRINGS_PER_CORNER * node_sum(cell_k)
    csum = SPRINGS_PER_CORNER * node_sum(cell_c)
    present = mass > 0
    safe_m = torch.where(present, mass, torch.ones_like(mass))
    K = (2 * ksum + contact_k) / safe_m
    C = (2 * csum + damping) / safe_m
    h = 4.0 / (C + torch.sqrt(C * C + 4 * K)).clamp_min(1e-300)
    h = torch.where(present, h, torch.full_like(h, math.inf))
    return h.flatten(0, 2).amin(0)


def build_lattice(robots: Robots, cfg: SimConfig) -> Lattice:
    """Lattice of a batch of robots under ``cfg`` (dtype and device from cfg)."""
    dev, dt_ = cfg.torch_device, cfg.torch_dtype
    L = cfg.voxel_size
    material = robots.material.to(dev).permute(1, 2, 3, 0)  # [X, Y, Z, B]
    present = material > 0
    X, Y, Z, B = material.shape
    cell_E = torch.where(material == HARD, cfg.hard_modulus, cfg.youngs_modulus).to(dt_)
    cell_E = cell_E * present
    m_v = cfg.density * L**3
    cell_m = present.to(dt_) * m_v
    cell_k = SPRING_FACTOR * cell_E * L
    # Each voxel spring joins two corner masses m_v/8: reduced mass m_v/16. Voxelyze's
    # internal damping 0.5 * zeta * 2 sqrt(k m), with that pair mass.
    cell_c = cfg.internal_damping * torch.sqrt(cell_k * (m_v / 16.0))

    mass = node_sum(cell_m) / 8.0
    node_EL = node_sum(cell_E * L) / 8.0  # the node's share of its voxels' E*L
    crit = 2.0 * torch.sqrt(mass * node_EL)  # Voxelyze's 2 sqrt(m E L), per node
    # Global damping is kept proportional to mass (at the tissue's E), so that drag on
    # a deforming body sums to -c * momentum: no self-propulsion through the "ether".
    global_c = cfg.global_damping * 2.0 * mass * math.sqrt(cfg.youngs_modulus * L / m_v)
    contact_k = node_EL if cfg.floor else torch.zeros_like(node_EL)
    contact_c = cfg.floor_damping * crit if cfg.floor else torch.zeros_like(crit)

    fixed_cells = torch.zeros_like(present) if robots.fixed is None else (
        robots.fixed.to(dev).permute(1, 2, 3, 0) & present)
    fixed_nodes = node_sum(fixed_cells.to(dt_)) > 0
    has_node = mass > 0
    movable = (has_node & ~fixed_nodes).to(dt_)
    inv_mass = torch.where(movable > 0, 1.0 / torch.where(has_node, mass, 1.0), 0.0)

    # Rest positions: node (i, j, k) at (iL, jL, kL); with a floor, lower the body so its
    # lowest voxel rests on z = 0.
    axes = [torch.arange(n + 1, device=dev, dtype=dt_) * L for n in (X, Y, Z)]
    gx, gy, gz = torch.meshgrid(*axes, indexing="ij")
    rest_x = torch.stack([gx, gy, gz])[..., None].expand(3, X + 1, Y + 1, Z + 1, B).clone()
    exists = present.flatten(0, 2).any(0)
    if cfg.floor:
        kz = torch.arange(Z, device=dev).view(1, 1, Z, 1).expand_as(material)
        lowest = torch.where(present, kz, Z).flatten(0, 2).amin(0)
        lowest = torch.where(exists, lowest, 0).to(dt_)
        rest_x[2] -= lowest * L

    if cfg.dt is not None:
        dt = torch.full((B,), cfg.dt, device=dev, dtype=dt_)
    else:
        h = stable_dt(cell_k, cell_c, mass, contact_k, global_c + contact_c)
        dt = cfg.dt_fraction * torch.where(torch.isfinite(h), h, 1.0)
    frequency = robots.frequency.to(dev, dt_)
    settle_steps, end_steps = evaluation_schedule(cfg, frequency, dt, exists)

    actuation, sin_phase, cos_phase = actuation_fields(robots, cfg)
    return Lattice(
        rest_x=rest_x,
        mass=mass,
        inv_mass=inv_mass,
        movable=movable,
        cell_k=cell_k,
        cell_c=cell_c,
        actuation=actuation,
        sin_phase=sin_phase,
        cos_phase=cos_phase,
        contact_k=contact_k,
        contact_c=contact_c,
        global_c=global_c,
        dt=dt,
        frequency=frequency,
        settle_steps=settle_steps,
        end_steps=end_steps,
        exists=exists,
    )
