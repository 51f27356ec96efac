"""Grid -> beam model: rigid voxels, face links, their stiffness, damping and time step.

Each voxel is a rigid body of mass m = rho L^3 and moment of inertia I = m L^2 / 6
(Voxelyze's isotropic approximation). Every pair of face neighbours is joined by one
link, a linear 12-degree-of-freedom beam of length L and square cross-section L^2 with
Young's modulus E_link = 2 E1 E2 / (E1 + E2) (the two halves in series) and
G = E_link / (2 (1 + nu)). Its stiffness terms (Hiller & Lipson 2014; Voxelyze's
CVX_MaterialLink) are

    a1 = E A / L   = E L          axial                           [N/m]
    a2 = G J / L   = E L^3 / (12 (1 + nu))  torsion, J = L^4 / 6   [N m]
    b1 = 12 E I / L^3 = E L       transverse shear, I = L^4 / 12   [N/m]
    b2 = 6 E I / L^2  = E L^2 / 2  shear-bending coupling          [N]
    b3 = 2 E I / L    = E L^3 / 6  bending (4 E I / L = 2 b3)       [N m]

Layout: the batch axis is innermost. Voxel fields live on a grid padded by one empty
cell at the high end of each axis, ``[X+1, Y+1, Z+1, B]`` ("cells"), so that the link of
every voxel towards +axis is one dense slice; link fields are ``[3, X, Y, Z, B]``, the
first axis being the link's direction (0: +x, 1: +y, 2: +z) from cell (i, j, k).
"""

from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn.functional as F

from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import Robots
from torchsoft.physics.schedule import actuation_fields, evaluation_schedule
from torchsoft.physics.world import placement
from torchsoft.types import HARD, Tensor


def pad_high(field: Tensor) -> Tensor:
    """[X, Y, Z, ...] -> [X+1, Y+1, Z+1, ...], one zero cell appended along each grid axis."""
    extra = field.dim() - 3
    return F.pad(field, (0, 0) * extra + (0, 1, 0, 1, 0, 1))


def neighbour(cells: Tensor, axis: int, grid: tuple[int, int, int]) -> Tensor:
    """The padded-cell field of each link's +axis voxel: [..., X, Y, Z, B] slices of
    ``cells`` [..., X+1, Y+1, Z+1, B] shifted by one along ``axis``."""
    X, Y, Z = grid
    lead = cells.dim() - 4
    start = [0, 0, 0]
    start[axis] = 1
    index = (slice(None),) * lead + tuple(slice(s, s + n) for s, n in zip(start, grid,
                                                                          strict=True))
    return cells[index]


def own(cells: Tensor, grid: tuple[int, int, int]) -> Tensor:
    """The padded-cell field of each link's own (-axis end) voxel: [..., X, Y, Z, B]."""
    lead = cells.dim() - 4
    return cells[(slice(None),) * lead + tuple(slice(0, n) for n in grid)]


def link_pairs(cells: Tensor, grid: tuple[int, int, int]) -> tuple[Tensor, Tensor]:
    """(own end broadcast over the link axis, +axis ends stacked): [..., 1 | 3, X, Y, Z, B]."""
    lead = cells.dim() - 4
    a = own(cells, grid).unsqueeze(lead)
    b = torch.stack([neighbour(cells, d, grid) for d in range(3)], dim=lead)
    return a, b


@dataclasses.dataclass(frozen=True, slots=True)
class BeamBody:
    """Static per-robot quantities of B robots, batch axis innermost.

    Attributes:
        rest_x: [3, X+1, Y+1, Z+1, B] metres, voxel centres at rest (body on the floor).
        present: [X+1, Y+1, Z+1, B] bool, the voxels (padding cells are empty).
        movable: [X+1, Y+1, Z+1, B] 1.0 for free voxels, 0.0 for empty or clamped ones.
        link_E: [3, X, Y, Z, B] Pa, each link's E (0 where no link).
        link_sqrt_E: [3, X, Y, Z, B] sqrt(Pa), its square root (for the dashpots).
        damping_rate: [X+1, Y+1, Z+1, B] sqrt(kg)/s, Voxelyze's link damping multiplier
            2 zeta_int sqrt(m) / dt of each voxel (0 where empty).
        global_c: [X+1, Y+1, Z+1, B] N s/m, zeta_g 2 sqrt(m E L) on the velocity.
        global_c_rot: [X+1, Y+1, Z+1, B] N m s, zeta_g 2 sqrt(I E L^3) on the angular velocity
            (VX1 applies 10x that to the angular momentum after the moments: step.py).
        floor_k: [X+1, Y+1, Z+1, B] N/m, the floor's penetration stiffness 2 E L (0 without).
        floor_c: [X+1, Y+1, Z+1, B] N s/m, zeta_c 2 sqrt(m E L) on the normal velocity.
        actuation: [X+1, Y+1, Z+1, B] muscle amplitude (0 elsewhere).
        sin_phase, cos_phase: [X+1, Y+1, Z+1, B] sin and cos of 2 pi phase (0 for non-muscle).
        dt: [B] s, time step per robot.
        frequency: [B] Hz.
        settle_steps: [B] long, the step at which the settle ends.
        end_steps: [B] long, the step at which the robot's evaluation ends.
        exists: [B] bool, robots with at least one voxel.
        strain_share: [2, 3, X+1, Y+1, Z+1, B] each voxel's weights of its -axis and +axis
            links' strains in its strain per axis, and
        tension: [3, X+1, Y+1, Z+1, B] bool, its axes in tension (strain_weights; for
            SimConfig.volumetric).
    """

    rest_x: Tensor
    present: Tensor
    movable: Tensor
    link_E: Tensor
    link_sqrt_E: Tensor
    damping_rate: Tensor
    global_c: Tensor
    global_c_rot: Tensor
    floor_k: Tensor
    floor_c: Tensor
    actuation: Tensor
    sin_phase: Tensor
    cos_phase: Tensor
    dt: Tensor
    frequency: Tensor
    settle_steps: Tensor
    end_steps: Tensor
    exists: Tensor
    strain_share: Tensor
    tension: Tensor

    @property
    def batch_size(self) -> int:
        return self.dt.shape[0]

    @property
    def grid(self) -> tuple[int, int, int]:
        return tuple(self.link_E.shape[1:4])  # type: ignore[return-value]

    @property
    def link_mask(self) -> Tensor:
        """[3, X, Y, Z, B] bool, the links that exist."""
        return self.link_E > 0



def strain_weights(cells_E: Tensor, link_E: Tensor, fixed: Tensor) -> tuple[Tensor, Tensor]:
    """Each voxel's weights of its links' strains per axis, and which axes are in tension,
    for the volumetric stress (volume.py; Voxelyze's CVX_Voxel::strain).

    Args:
        cells_E: [X+1, Y+1, Z+1, B] each voxel's Young's modulus (0 where empty).
        link_E: [3, X, Y, Z, B] each link's (0 where none).
        fixed: [X+1, Y+1, Z+1, B] bool, clamped voxels.

    Returns:
        share [2, 3, X+1, Y+1, Z+1, B]: per voxel and axis, the weight of the link on its
        -axis side (row 0) and on its +axis side (row 1) in its strain on that axis (0
        where no link; halved where it has both); tension [3, X+1, Y+1, Z+1, B] bool.
    """
    grid = tuple(link_E.shape[1:4])
    E = cells_E.double()
    share = torch.zeros((2, 3, *cells_E.shape), dtype=torch.float64, device=cells_E.device)
    for d in range(3):
        exists = link_E[d] > 0
        e_neg, e_pos = own(E, grid), neighbour(E, d, grid)  # the link's - and + voxels
        ratio = e_pos / torch.where(exists, e_neg, 1.0)  # CVX_Link::strainRatio
        neighbour(share[0, d], d, grid)[:] = torch.where(exists, 2 * ratio / (1 + ratio), 0.0)
        own(share[1, d], grid)[:] = torch.where(exists, 2 / (1 + ratio), 0.0)
    # A voxel takes at most the whole of a link's strain (Voxelyze's split gives a soft
    # voxel up to 2x next to a hard one): the volumetric stress reads these strains one
    # step late, and with that doubling its feedback through the transverse strains has a
    # loop gain above 1, so a resting body of mixed hard and soft voxels diverged at any
    # dt (as Voxelyze does: it stops on a NaN). Bodies of one material are unchanged.
    share = share.clamp_max(1.0)
    bonds = (share > 0).sum(0)  # [3, ...] links per axis
    share = torch.where(bonds == 2, 0.5 * share, share)
    tension = (bonds == 2) | (fixed & (bonds == 1))
    return share.to(cells_E.dtype), tension


def e_hat(poisson_ratio: float) -> float:
    """E_hat / E = 1 / ((1 - 2 nu)(1 + nu)), the constrained (p-wave) modulus over E: the
    axial stiffness of Voxelyze's dt rule and the modulus of its volumetric stress."""
    return 1.0 / ((1.0 - 2.0 * poisson_ratio) * (1.0 + poisson_ratio))


def recommended_dt(link_E: Tensor, cell_E: Tensor, mass: float, voxel_size: float,
                   stiffening: float) -> Tensor:
    """Voxelyze's recommended step per robot: one radian of its stiffest axial mode.

    dt = 1 / (2 pi sqrt(k_max / m)), with k = stiffening E L the link's axial stiffness at
    rest (E L^2 / L) and m the smaller of the two voxel masses. VX1 (CVX_Sim::CalcMaxDt
    without volume effects) takes stiffening 1; VX2 takes E_hat / E = 1 / ((1 - 2 nu)
    (1 + nu)), the constrained (p-wave) modulus. At E = 5 MPa, L = 1 cm, m = 1 kg that is
    7.12e-4 s (0.9 of it 6.41e-4 s) for VX1, and with nu = 0.35 4.53e-4 s (4.08e-4 s) for
    VX2. A robot without links uses E L / m of its voxels. Hard voxels (E 100x) set a
    10x smaller step for their robot.

    Args:
        link_E: [3, X, Y, Z, B] Pa (0 where no link).
        cell_E: [X, Y, Z, B] Pa (0 where empty).

    Returns:
        [B] seconds (1.0 for a robot without voxels).
    """
    k_link = (link_E * stiffening * voxel_size).flatten(0, 3).amax(0)  # [B]
    k_voxel = (cell_E * voxel_size).flatten(0, 2).amax(0)
    k = torch.where(k_link > 0, k_link, k_voxel)
    dt = 1.0 / (2.0 * math.pi * torch.sqrt(k / mass).clamp_min(1e-300))
    return torch.where(k > 0, dt, torch.ones_like(dt))


def build_body(robots: Robots, cfg: SimConfig) -> BeamBody:
    """The beam model of a batch of robots under ``cfg`` (dtype and device from cfg)."""
    dev, dt_ = cfg.torch_device, cfg.torch_dtype
    L = cfg.voxel_size
    material = robots.material.to(dev).permute(1, 2, 3, 0)  # [X, Y, Z, B]
    X, Y, Z, B = material.shape
    grid = (X, Y, Z)
    present = material > 0
    cell_E = torch.where(material == HARD, cfg.hard_modulus, cfg.youngs_modulus).to(dt_) * present
    m = cfg.density * L**3
    inertia = m * L * L / 6.0

    cells_E = pad_high(cell_E)  # [X+1, Y+1, Z+1, B]
    e_a, e_b = link_pairs(cells_E, grid)  # [1, X, Y, Z, B], [3, X, Y, Z, B]
    link_E = torch.where((e_a > 0) & (e_b > 0), 2 * e_a * e_b / (e_a + e_b).clamp_min(1e-30),
                         torch.zeros_like(e_b))

    cells_present = pad_high(present)
    fixed = torch.zeros_like(present) if robots.fixed is None else (
        robots.fixed.to(dev).permute(1, 2, 3, 0) & present)
    movable = (cells_present & ~pad_high(fixed)).to(dt_)

    if cfg.dt is not None:
        dt = torch.full((B,), cfg.dt, device=dev, dtype=dt_)
    else:
        stiffening = 1.0 if cfg.preset.time_step == "e_l" else e_hat(cfg.poisson_ratio)
        dt = cfg.dt_fraction * recommended_dt(link_E, cell_E, m, L, stiffening)
    frequency = robots.frequency.to(dev, dt_)
    exists = present.flatten(0, 2).any(0)
    settle_steps, end_steps = evaluation_schedule(cfg, frequency, dt, exists)

    sqrt_mel = torch.sqrt(m * cells_E * L)  # sqrt(m E L), 0 where empty
    sqrt_iel3 = torch.sqrt(inertia * cells_E * L**3)
    floor_k = 2.0 * cells_E * L if cfg.floor else torch.zeros_like(cells_E)
    floor_c = cfg.floor_damping * 2.0 * sqrt_mel if cfg.floor else torch.zeros_like(cells_E)
    damping_rate = (2.0 * math.sqrt(m) * cfg.internal_damping) * cells_present.to(dt_) / dt

    # Rest positions: cell (i, j, k) centred at ((i+.5)L, (j+.5)L, (k+.5)L); with a floor,
    # the body is lowered so that its lowest voxel rests on z = 0. Padding cells sit at
    # their grid places too, so that every link slice holds finite numbers.
    axes = [(torch.arange(n + 1, device=dev, dtype=dt_) + 0.5) * L for n in grid]
    gx, gy, gz = torch.meshgrid(*axes, indexing="ij")
    rest_x = torch.stack([gx, gy, gz])[..., None].expand(3, X + 1, Y + 1, Z + 1, B).clone()
    if cfg.floor:
        kz = torch.arange(Z, device=dev).view(1, 1, Z, 1).expand_as(material)
        lowest = torch.where(present, kz, Z).flatten(0, 2).amin(0)
        rest_x[2] -= torch.where(exists, lowest, 0).to(dt_) * L
    if cfg.floor and not cfg.world.flat:  # on the ground: lifted (on steps, moved) onto it
        rest_x += placement(cfg.world, rest_x, cells_present, L)[:, None, None, None, :]

    actuation, sin_phase, cos_phase = (pad_high(f) for f in actuation_fields(robots, cfg))
    strain_share, tension = strain_weights(cells_E, link_E, pad_high(fixed))
    return BeamBody(
        rest_x=rest_x,
        present=cells_present,
        movable=movable,
        link_E=link_E,
        link_sqrt_E=torch.sqrt(link_E),
        damping_rate=damping_rate,
        global_c=cfg.global_damping * 2.0 * sqrt_mel,
        global_c_rot=cfg.global_damping * 2.0 * sqrt_iel3,
        floor_k=floor_k,
        floor_c=floor_c,
        actuation=actuation,
        sin_phase=sin_phase,
        cos_phase=cos_phase,
        dt=dt,
        frequency=frequency,
        settle_steps=settle_steps,
        end_steps=end_steps,
        exists=exists,
        strain_share=strain_share,
        tension=tension,
    )
