"""Self-collision between a robot's voxels that are not close in the lattice (VX_Collision).

As in Voxelyze, each surface voxel is a sphere-like envelope of radius 0.625 s L (s its
actuation size factor). Two surface voxels i, j at centre distance r overlap by
delta = 0.625 L (s_i + s_j) - r; when delta > 0 they are pushed apart along the unit
vector u from i to j with

    f = u (k delta + c (v_i - v_j) . u),   on j: +f, on i: -f,

k = 2 / (1/k_i + 1/k_j) with k_v = 2 E_v L (the floor's penetration stiffness) and
c = (c_i + c_j) / 2 with c_v = zeta_c 2 sqrt(m E_v L) (the floor's damping; Voxelyze has
one collision damping ratio for both).

Which pairs. Voxels joined by a path of at most 5 links never collide (Voxelyze's
"nearby" list: twice the watch radius 2 * 0.75 + 1 = 2.5 voxels), nor do interior
voxels. These candidate pairs are fixed per robot at build time.

Contacts are exact: at every step, every candidate pair that overlaps pushes. Only the
pairs of a near list are checked in a step: the candidates that were within the watch
radius W = 2.5 L (Voxelyze's) when it was built. Two voxels touch only within
D = 2 * 0.625 L * s_max (s_max: the robot's largest actuation factor). A pair's distance
changes by at most the diagonal of the box that bounds the robot's voxel displacements
since the list was built (a common translation does not count), so while that diagonal
is below W - D every pair that can touch is on the list (`near_margin`, with 2% to
spare), and the list is rebuilt, per robot, only when it is not (Voxelyze also rebuilds
on movement, when a voxel has moved 0.5 L). The forces do not
depend on when a list was rebuilt: a rebuild every step gives bit-identical results.

Batch invariance: a robot's pairs are listed in a canonical order (by its own cell
indices) and padded after its own entries; a padding or non-touching pair adds exactly
0.0, so a robot's forces do not depend on the list's length or on other robots.
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F

from torchsoft.physics.beam import quaternion as qt
from torchsoft.physics.beam.body import BeamBody, pad_high
from torchsoft.physics.config import SWING, WATCH_RADIUS, SimConfig
from torchsoft.physics.robots import Robots
from torchsoft.types import HARD, Tensor

# VX2 excludes pairs within int(2 * WATCH_RADIUS) = 5 links. VX1 (voxcad-code-2014,
# CVXS_BondCollision and CVX_Sim::CalcL1Bonds): contact within 0.75 (s_i + s_j) L,
# stiffness E L with E the pair's 2 E_i E_j / (E_i + E_j), no damping, and voxels within
# int(1.5 * CollisionHorizon 2) = 3 links never collide. VX1 keeps the pairs within 2 L and
# refreshes them after 0.5 L of motion, so it can miss a contact between refreshes; here
# every pair that can touch is on the near list, as for VX2. The envelope, the exclusion
# depth and the contact law are the preset's (physics/preset.py).


@dataclasses.dataclass(frozen=True, slots=True)
class CollisionPairs:
    """Candidate pairs per robot, padded to P entries.

    Attributes:
        first, second: [P, B] long (int32 from native.candidate_pairs), flat indices into
            the [X+1, Y+1, Z+1] cells, first < second.
        valid: [P, B] bool, real (not padding) entries.
        stiffness: [P, B] N/m, k of the pair.
        damping: [P, B] N s/m, c of the pair.
    """

    first: Tensor
    second: Tensor
    valid: Tensor
    stiffness: Tensor
    damping: Tensor

    def select(self, keep: Tensor) -> CollisionPairs:
        """The entries where ``keep`` [P, B] holds, compacted per robot in their order."""
        slot, valid = compact(keep)
        return CollisionPairs(**{f.name: torch.gather(getattr(self, f.name), 0, slot)
                                 for f in dataclasses.fields(self) if f.name != "valid"},
                              valid=valid)


NearList = CollisionPairs


def compact(mask: Tensor) -> tuple[Tensor, Tensor]:
    """Per robot, the positions of the True entries of ``mask`` [M, B] in ascending order.

    Returns:
        slot: [K, B] long positions (K the largest count; padding points at position 0).
        valid: [K, B] bool.
    """
    M, B = mask.shape
    count = mask.sum(0)  # [B]
    K = int(count.max()) if B else 0
    rank = mask.long().cumsum(0) - 1  # [M, B]
    target = torch.where(mask, rank, K)  # non-selected go to a spill row
    slot = torch.zeros((K + 1, B), dtype=torch.long, device=mask.device)
    positions = torch.arange(M, device=mask.device).view(M, 1).expand(M, B)
    slot.scatter_(0, target, positions)
    valid = torch.arange(K, device=mask.device).view(K, 1) < count.view(1, B)
    return torch.where(valid, slot[:K], 0), valid


def _dilate(reach: Tensor, present: Tensor) -> Tensor:
    """One link step of a breadth-first search over face neighbours; grid axes 1..3."""
    grown = reach.clone()
    padded = F.pad(reach, (0, 0, 1, 1, 1, 1, 1, 1))
    X, Y, Z = reach.shape[1:4]
    for axis in (1, 2, 3):
        for shift in (0, 2):
            index = [slice(None), slice(1, X + 1), slice(1, Y + 1), slice(1, Z + 1)]
            index[axis] = slice(shift, shift + reach.shape[axis])
            grown |= padded[tuple(index)]
    return grown & present


def candidate_pairs(robots: Robots, cfg: SimConfig) -> CollisionPairs:
    """Surface-voxel pairs farther apart than the preset's link_exclusion_depth links, per
    robot."""
    dev = cfg.torch_device
    material = robots.material.to(dev).permute(1, 2, 3, 0)  # [X, Y, Z, B]
    X, Y, Z, B = material.shape
    present = material > 0
    inner = F.pad(present, (0, 0, 1, 1, 1, 1, 1, 1))
    interior = present.clone()
    for axis in range(3):
        for shift in (0, 2):
            index = [slice(1, X + 1), slice(1, Y + 1), slice(1, Z + 1)]
            index[axis] = slice(shift, shift + material.shape[axis])
            interior &= inner[tuple(index)]
    surface = present & ~interior
    N = X * Y * Z
    cells = torch.arange(N, device=dev)
    # Flat padded-cell index of each unpadded cell.
    i, j, k = torch.unravel_index(cells, (X, Y, Z))
    padded_index = (i * (Y + 1) + j) * (Z + 1) + k  # [N]

    firsts, seconds, valids = [], [], []
    per_batch = max(1, (1 << 22) // (N * N))  # bound the [N, X, Y, Z, b] search to ~4 M cells
    upper = cells.view(N, 1) < cells.view(1, N)  # [N, N], i < j
    for start in range(0, B, per_batch):
        sub = present[..., start:start + per_batch]  # [X, Y, Z, b]
        b = sub.shape[-1]
        reach = torch.zeros((N, X, Y, Z, b), dtype=torch.bool, device=dev)
        reach.view(N, N, b)[cells, cells] = sub.reshape(N, b)
        for _ in range(cfg.preset.link_exclusion_depth):
            reach = _dilate(reach, sub.unsqueeze(0))
        surf = surface[..., start:start + per_batch].reshape(N, b)
        far = ~reach.view(N, N, b) & surf.view(N, 1, b) & surf.view(1, N, b) & upper[..., None]
        slot, valid = compact(far.view(N * N, b))  # [K_b, b]
        firsts.append(padded_index[slot // N])
        seconds.append(padded_index[slot % N])
        valids.append(valid)
    P = max((v.shape[0] for v in valids), default=0)

    def padded(parts: list[Tensor]) -> Tensor:
        if not parts:
            return torch.zeros((0, B), dtype=torch.long, device=dev)
        return torch.cat([F.pad(t, (0, 0, 0, P - t.shape[0])) for t in parts], dim=1)

    first, second, valid = padded(firsts), padded(seconds), padded(valids).bool()
    return pair_terms(robots, cfg, first, second, valid)


def pair_terms(robots: Robots, cfg: SimConfig, first: Tensor, second: Tensor,
               valid: Tensor) -> CollisionPairs:
    """The candidate pairs (first, second, valid: [P, B]) with their stiffness and damping."""
    dev, dt_ = cfg.torch_device, cfg.torch_dtype
    material = robots.material.to(dev).permute(1, 2, 3, 0)  # [X, Y, Z, B]
    present = material > 0
    L = cfg.voxel_size
    cell_E = pad_high(torch.where(material == HARD, cfg.hard_modulus, cfg.youngs_modulus)
                      .to(dt_) * present).flatten(0, 2)  # [N1, B]
    e1, e2 = torch.gather(cell_E, 0, first), torch.gather(cell_E, 0, second)
    if cfg.preset.collision == "series_undamped":  # E L of the pair's series modulus
        # (VX1's CVXS_BondCollision), undamped
        zero = torch.zeros_like(e1)
        stiffness = torch.where(valid, 2 * e1 * e2 / (e1 + e2).clamp_min(1e-30) * L, zero)
        return CollisionPairs(first=first, second=second, valid=valid, stiffness=stiffness,
                              damping=zero)
    k1, k2 = 2 * e1 * L, 2 * e2 * L
    stiffness = torch.where(valid, 2 / (1 / k1.clamp_min(1e-30) + 1 / k2.clamp_min(1e-30)), 0.0)
    m = cfg.density * L**3
    c1, c2 = (cfg.floor_damping * 2 * torch.sqrt(m * e * L) for e in (e1, e2))
    damping = torch.where(valid, 0.5 * (c1 + c2), 0.0)
    return CollisionPairs(first=first, second=second, valid=valid, stiffness=stiffness,
                          damping=damping)


def _ends(field: Tensor, pairs: CollisionPairs) -> tuple[Tensor, Tensor]:
    """A cell field [C, X+1, Y+1, Z+1, B] at both ends of each pair: [C, K, B] twice."""
    flat = field.flatten(1, 3)  # [C, N1, B]
    C = flat.shape[0]
    K, B = pairs.first.shape
    a = torch.gather(flat, 1, pairs.first.unsqueeze(0).expand(C, K, B))
    b = torch.gather(flat, 1, pairs.second.unsqueeze(0).expand(C, K, B))
    return a, b


def contact_reach(body: BeamBody, cfg: SimConfig) -> Tensor:
    """[B] the farthest two of a robot's voxels can be apart and touch (m): twice the
    largest contact radius its actuation reaches. Every size factor is at most 1 + |a|:
    the phase controller's is 1 + a sin(2 pi (f t + phase)), a closed-loop robot's
    1 + a tanh(...)."""
    s_max = 1 + SWING * body.actuation.abs().flatten(0, 2).amax(0)  # [B]
    return 2 * cfg.preset.contact_envelope * cfg.voxel_size * s_max


def near_margin(body: BeamBody, cfg: SimConfig) -> Tensor:
    """[B] how far (m^2, squared) a robot's voxels may have moved since its near list was
    built before a pair off the list could touch: (0.98 (W - D))^2 for the diagonal of the
    box that bounds their displacements (a pair's distance changes by at most that), W
    the watch radius and D the contact reach (-1 where D >= W, so that such a robot
    rebuilds every step)."""
    gap = WATCH_RADIUS * cfg.voxel_size - contact_reach(body, cfg)
    return torch.where(gap > 0, (0.98 * gap) ** 2, -1.0)


def moved_off(near_x: Tensor, x: Tensor, present: Tensor, margin2: Tensor) -> Tensor:
    """[B] whether the box that bounds a robot's voxel displacements since near_x has a
    squared diagonal past margin2 (a common translation moves no pair closer, and does
    not count)."""
    d = (x - near_x).flatten(1, 3)  # [3, N1, B]
    inside = present.flatten(0, 2)
    hi = torch.where(inside, d, -torch.inf).amax(1)
    lo = torch.where(inside, d, torch.inf).amin(1)
    span = (hi - lo).clamp_min(0.0)  # [3, B] (0 for a robot without voxels)
    return (span * span).sum(0) > margin2


def near_list(pairs: CollisionPairs, x: Tensor, cfg: SimConfig) -> NearList:
    """The candidate pairs whose centres lie within the watch radius (2.5 L)."""
    a, b = _ends(x, pairs)
    d = b - a
    close = (d * d).sum(0) < (WATCH_RADIUS * cfg.voxel_size) ** 2
    return pairs.select(close & pairs.valid)


def contact_forces(near: NearList, x: Tensor, v: Tensor, size: Tensor,
                   cfg: SimConfig) -> Tensor:
    """[3, X+1, Y+1, Z+1, B] self-collision forces on every voxel (world frame)."""
    xa, xb = _ends(x, near)  # [3, K, B]
    va, vb = _ends(v, near)
    sa, sb = _ends(size.unsqueeze(0), near)
    d = xb - xa
    r = qt.sqrt(qt.dot(d, d))  # [K, B], as the kernel
    overlap = cfg.preset.contact_envelope * cfg.voxel_size * (sa[0] + sb[0]) - r
    unit = d / r.clamp_min(1e-30)
    approach = qt.dot(va - vb, unit)
    magnitude = near.stiffness * overlap + near.damping * approach
    touching = (overlap > 0) & near.valid
    f = torch.where(touching, unit * magnitude, 0.0)  # on the second voxel; minus on the first
    force = torch.zeros_like(x).flatten(1, 3)  # [3, N1, B]
    K, B = near.first.shape
    force.scatter_add_(1, near.second.unsqueeze(0).expand(3, K, B), f)
    force.scatter_add_(1, near.first.unsqueeze(0).expand(3, K, B), -f)
    return force.view_as(x)

