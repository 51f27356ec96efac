"""Forces and moments of the face links, computed in each link's own frame.

For a link from voxel a (at the -axis end) to voxel b (+axis), every quantity is taken
into the frame of voxel a with the link's axis turned onto +x (Voxelyze's ``toAxisX``),
then turned once more by the shortest rotation that puts the chord from a to b on +x.
In that frame the common rigid rotation of the pair is gone and what is left is small
whenever the material is strained little, however far the pair has turned:

    e  = |d| - L0            axial extension, L0 = (s_a + s_b) L / 2 (rest size from
                             the two voxels' actuation factors)
    t1 = rotvec(q_align)                   voxel a's rotation relative to the chord
    t2 = rotvec(conj(qa' conj(q_align)) qb')   voxel b's rotation relative to the chord

with the beam terms of body.py (chord offsets are zero in this frame):

    F_a = ( E A e / L0,  -b2 (t1z + t2z),  b2 (t1y + t2y) ),   F_b = -F_a
    M_a = ( a2 (t2x - t1x),  -b3 (2 t1y + t2y),  -b3 (2 t1z + t2z) )
    M_b = ( a2 (t1x - t2x),  -b3 (t1y + 2 t2y),  -b3 (t1z + 2 t2z) )

(with SimConfig.volumetric the axial term is Voxelyze's E_hat ((1 - nu) e / L0 + nu S)
over the voxels' Poisson-shrunk cross-section instead: volume.py; VX1, voxcad-code-2014,
takes the strain over the original length, E A e / L: CVXS_BondInternal::CalcLinForce)

Damping (Voxelyze's "bond" damping) acts on the change of (e, t1, t2) since the last
step, a finite-difference rate in the link's co-rotating frame, so rigid motion is never
damped: with half-deltas de = (e - e_old)/2 and dt_i = (t_i - t_i,old)/2 and each end's
multiplier D = 2 zeta_int sqrt(m) / dt,

    p   = ( sqrt(a1) de,  -sqrt(b2 L/2) (dt1z + dt2z),  sqrt(b2 L/2) (dt1y + dt2y) )
    F_a += D_a p,  F_b -= D_b p
    M_a -= D_a/2 ( -sqrt(a2 L^2/6) (dt2x - dt1x),  sqrt(b3 L^2/6) (2 dt1y + dt2y),
                   sqrt(b3 L^2/6) (2 dt1z + dt2z) )
    M_b -= D_b/2 (  sqrt(a2 L^2/6) (dt2x - dt1x),  sqrt(b3 L^2/6) (dt1y + 2 dt2y),
                   sqrt(b3 L^2/6) (dt1z + 2 dt2z) )

Finally all four vectors are turned back to the world frame by the link frame's
orientation (qa' conj(q_align)), as one rotation matrix. Where Voxelyze switches
between a small-angle frame (voxel a's) and this chord frame with hysteresis, this model
always uses the chord frame: the two agree to first order, and one formula has no
per-link branch.
"""

from __future__ import annotations

import dataclasses
import math

import torch

from torchsoft.physics.beam import quaternion as qt
from torchsoft.physics.beam import volume
from torchsoft.physics.beam.body import BeamBody, e_hat, link_pairs
from torchsoft.types import Tensor

_H = math.sqrt(0.5)
# Per link axis, the rotation P from the "link along +x" frame to the voxel's own frame:
# identity for x, +90 degrees about z for y (x -> y), -90 degrees about y for z (x -> z).
AXIS_FRAMES = ((1.0, 0.0, 0.0, 0.0), (_H, 0.0, 0.0, _H), (_H, 0.0, -_H, 0.0))


@dataclasses.dataclass(frozen=True, slots=True)
class LinkTerms:
    """Beam coefficients of one material, per unit Young's modulus (multiply by E or sqrt E).

    a1, b1 [m], b2 [m^2], b3, a2 [m^3]; the dashpot terms are sqrt(k * inertia/mass) per
    sqrt(E): sq_a1 = sqrt(a1), sq_b2 = sqrt(b2 L / 2), sq_a2 = sqrt(a2 L^2 / 6),
    sq_b3 = sqrt(b3 L^2 / 6). e_hat = 1 / ((1 - 2 nu)(1 + nu)): E_hat / E, the modulus of
    the volumetric stress (volume.py).
    """

    area: float
    e_hat: float
    a2: float
    b2: float
    b3: float
    sq_a1: float
    sq_a2: float
    sq_b2: float
    sq_b3: float

    @staticmethod
    def of(voxel_size: float, poisson_ratio: float) -> LinkTerms:
        L = voxel_size
        a1, b2, b3 = L, L * L / 2.0, L**3 / 6.0
        a2 = L**3 / (12.0 * (1.0 + poisson_ratio))
        return LinkTerms(area=L * L, e_hat=e_hat(poisson_ratio), a2=a2, b2=b2, b3=b3,
                         sq_a1=math.sqrt(a1),
                         sq_a2=math.sqrt(a2 * L * L / 6.0), sq_b2=math.sqrt(b2 * L / 2.0),
                         sq_b3=math.sqrt(b3 * L * L / 6.0))


@dataclasses.dataclass(frozen=True, slots=True)
class LinkHistory:
    """Each link's deformation at the previous step, for the finite-difference damping.

    Attributes:
        extension: [3, X, Y, Z, B] metres, e = |d| - L0.
        rot_a: [3 (xyz), 3, X, Y, Z, B] radians, t1.
        rot_b: [3 (xyz), 3, X, Y, Z, B] radians, t2.
        voxel_strain: [3, X+1, Y+1, Z+1, B] the axial strains shared onto each voxel per
            axis (volume.voxel_strain), for the volumetric stress; zeros unless
            SimConfig.volumetric.
    """

    extension: Tensor
    rot_a: Tensor
    rot_b: Tensor
    voxel_strain: Tensor


def rest_history(body: BeamBody) -> LinkHistory:
    """The history of an unstrained body: zero extension and rotations."""
    e = torch.zeros_like(body.link_E)
    return LinkHistory(extension=e, rot_a=torch.zeros((3, *e.shape), dtype=e.dtype,
                                                      device=e.device),
                       rot_b=torch.zeros((3, *e.shape), dtype=e.dtype, device=e.device),
                       voxel_strain=torch.zeros_like(body.rest_x))


def _axis_frames(like: Tensor) -> Tensor:
    """The AXIS_FRAMES as one [4, 3, 1, 1, 1, 1] tensor."""
    return torch.tensor(AXIS_FRAMES, dtype=like.dtype, device=like.device).T.reshape(4, 3, 1, 1,
                                                                                    1, 1)


def link_forces(body: BeamBody, terms: LinkTerms, x: Tensor, q: Tensor, size: Tensor,
                history: LinkHistory, voxel_size: float, nu: float | None = None,
                strain_over_length: bool = False
                ) -> tuple[Tensor, Tensor, Tensor, Tensor, LinkHistory, Tensor]:
    """World-frame forces and moments of every link on its two voxels.

    Args:
        x: [3, X+1, Y+1, Z+1, B] voxel centres, metres.
        q: [4, X+1, Y+1, Z+1, B] voxel orientations (w, x, y, z).
        size: [X+1, Y+1, Z+1, B] each voxel's rest-size factor s(t).
        history: the links' deformation at the previous step.
        nu: Poisson's ratio for the volumetric stress (SimConfig.volumetric), or None
            for E e / L0 over L^2 (E e / L with ``strain_over_length``).
        strain_over_length: VX1's axial strain, over the original length L rather than the
            rest length (preset.strain_over_length).

    Returns:
        F_a, M_a (on the -axis voxel), F_b, M_b (on the +axis voxel), each
        [3, 3, X, Y, Z, B] (vector component, link axis, grid, batch); the new history;
        and each link's axial strain e/L0 [3, X, Y, Z, B].
    """
    grid = body.grid
    x_a, x_b = link_pairs(x, grid)  # [3, 1 | 3, X, Y, Z, B]
    q_a, q_b = link_pairs(q, grid)  # [4, 1 | 3, X, Y, Z, B]
    s_a, s_b = link_pairs(size, grid)  # [1 | 3, X, Y, Z, B]
    frame = _axis_frames(x).unsqueeze(1)
    # Both voxels' frames, turned so that the link axis is +x: [4, 2, 3, X, Y, Z, B].
    qa, qb = qt.multiply(torch.stack([q_a.expand_as(q_b), q_b], dim=1), frame).unbind(1)
    d = qt.rotate_inverse(qa, x_b - x_a)  # b from a, in qa's frame

    length = qt.sqrt(qt.dot(d, d).clamp_min(qt.TINY))
    q_align = qt.align_to_x(d, length)
    # The link frame's orientation in the world, and each end's rotation relative to the
    # chord, q_align and q_align conj(qa) qb = conj(frame) qb: [3, 3, X, Y, Z, B] each.
    frame_q = qt.multiply(qa, qt.conjugate(q_align))
    t1, t2 = qt.to_rotation_vector(torch.stack([q_align,
                                                qt.multiply(qt.conjugate(frame_q), qb)],
                                               dim=1)).unbind(1)
    rest = 0.5 * voxel_size * (s_a + s_b)  # [3, X, Y, Z, B]
    e = length - rest
    strain = e / rest

    E, sE = body.link_E, body.link_sqrt_E
    b2, b3, a2 = E * terms.b2, E * terms.b3, E * terms.a2
    bend = t1 + t2  # [3, ...]
    if nu is None and strain_over_length:
        axial = E * voxel_size * e  # E L^2 e / L
    elif nu is None:
        axial = E * terms.area * strain
    else:
        across, section = volume.transverse(history.voxel_strain, body.tension, nu)
        (across_a, across_b), (section_a, section_b) = (volume.link_ends(across),
                                                        volume.link_ends(section))
        stress = terms.e_hat * ((1 - nu) * strain + nu * (0.5 * (across_a + across_b)))
        axial = E * terms.area * ((0.5 * (section_a + section_b)) * stress)
    f_a = torch.stack([axial, -b2 * bend[2], b2 * bend[1]])
    m_a = torch.stack([a2 * (t2[0] - t1[0]), -b3 * (t1[1] + bend[1]), -b3 * (t1[2] + bend[2])])
    m_b = torch.stack([-m_a[0], -b3 * (t2[1] + bend[1]), -b3 * (t2[2] + bend[2])])

    # Damping on the half-changes since the last step (the link's co-rotating rates).
    de = 0.5 * (e - history.extension)
    r1 = 0.5 * (t1 - history.rot_a)
    r2 = 0.5 * (t2 - history.rot_b)
    r12 = r1 + r2
    sq_b2, sq_b3 = sE * terms.sq_b2, sE * terms.sq_b3
    p = torch.stack([sE * terms.sq_a1 * de, -sq_b2 * r12[2], sq_b2 * r12[1]])
    twist = sE * terms.sq_a2 * (r2[0] - r1[0])
    damp_a = torch.stack([-twist, sq_b3 * (r1[1] + r12[1]), sq_b3 * (r1[2] + r12[2])])
    damp_b = torch.stack([twist, sq_b3 * (r2[1] + r12[1]), sq_b3 * (r2[2] + r12[2])])
    rate_a, rate_b = link_pairs(body.damping_rate, grid)  # [1 | 3, X, Y, Z, B]
    f_b = -f_a - rate_b * p
    f_a = f_a + rate_a * p
    m_a = m_a - (0.5 * rate_a) * damp_a
    m_b = m_b - (0.5 * rate_b) * damp_b

    # One rotation matrix turns the four vectors back to the world: [3, 4, 3, X, Y, Z, B].
    to_world = qt.to_matrix(frame_q).unsqueeze(2)
    world = qt.apply(to_world, torch.stack([f_a, m_a, f_b, m_b], dim=1))
    shared = (history.voxel_strain if nu is None
              else volume.voxel_strain(body.strain_share, strain))
    history = LinkHistory(extension=e, rot_a=t1, rot_b=t2, voxel_strain=shared)
    return world[:, 0], world[:, 1], world[:, 2], world[:, 3], history, strain
