"""Voxelyze's volumetric (Poisson) effects on the links' axial stress (SimConfig.volumetric).

With Poisson's ratio nu != 0, Voxelyze (CVX_Voxel::strain, transverseArea and
transverseStrainSum; CVX_Link::updateForces; CVX_Material::stress) does not take a link's
axial force as E eps L^2:

1. Each voxel has a strain per axis: the shares of its links' axial strains on that axis
   at the previous step, averaged when it has a link on both sides. A voxel's share of a
   link's strain eps is 2 eps E_self / (E_self + E_other) (CVX_Link::axialStrain).
2. An axis is *in tension* when the voxel has links on both sides of it, or one link and
   is clamped. Unless all three are, the others take the contraction of a free body,
   p = (1 + the sum of the tension axes' strains)^(-nu) - 1.
3. A link along axis d then has the stress E_hat ((1 - nu) eps + nu S), E_hat =
   E / ((1 - 2 nu)(1 + nu)), with S the mean over its two voxels of the sum of their
   strains p on the two axes across d, acting on the mean of their cross-sections
   L^2 (1 + p') (1 + p'').

For a free bar this is E eps to first order (E_hat (1 - nu - 2 nu^2) = E); a voxel held
on every side stiffens towards E_hat (1 - nu). Step 1 reads the previous step's strains,
as Voxelyze does (a voxel's Poisson strain is cached at the first of its links to be
updated in a step, before that link's own strain is).

Only +, -, *, / and exact bit operations are used (the power by :func:`pow_neg`), so the
native kernel (native_step.cpp) rounds every lane the same way and equals this bit for bit.
"""

from __future__ import annotations

import math

import torch

from torchsoft.exact import ATANH, EXP, FLOAT_BITS, INV_LN2, LN2_HI, LN2_LO, pow2, series
from torchsoft.physics.beam.body import neighbour, own
from torchsoft.types import Tensor

# pow_neg: x is clamped to [POW_MIN, inf) (a voxel compressed to nothing, or NaN, which
# the divergence check catches through the positions anyway).
POW_MIN = 1e-6
SQRT2 = math.sqrt(2.0)
LN2 = math.log(2.0)
# ln(m) = 2 s atanh(s), z = s^2 <= 0.0295; exp(r) by its series, |r| <= 0.347 (exact.py)


def poisson_ratio(cfg) -> float | None:
    """The nu of the volumetric stress under ``cfg`` (a SimConfig), or None where it is
    off: SimConfig.volumetric False, or nu = 0, where Voxelyze's voxels are
    "xyz-independent" (plain E eps over L^2)."""
    return cfg.poisson_ratio if cfg.volumetric and cfg.poisson_ratio != 0 else None


def pow_neg(x: Tensor, nu: float) -> Tensor:
    """x^(-nu) elementwise for float32/64 x > 0 (clamped to POW_MIN), within 8 ulp.

    x = m 2^e with m in [sqrt(1/2), sqrt(2)) by the bits of x; ln m = 2 atanh(s),
    s = (m - 1) / (m + 1), by its series; then exp(t), t = -nu ln x, as 2^k exp(r) with
    k = floor(t / ln 2 + 1/2) and 2^k built from its bits.
    """
    itype, mant, bias = FLOAT_BITS[x.dtype]
    x = torch.where(x > POW_MIN, x, POW_MIN)
    bits = x.view(itype)
    e = (bits >> mant) - bias
    m = ((bits & ((1 << mant) - 1)) | (bias << mant)).view(x.dtype)  # [1, 2)
    big = m > SQRT2
    m = torch.where(big, m * 0.5, m)
    e = torch.where(big, e + 1, e)
    s = (m - 1) / (m + 1)
    log_x = e.to(x.dtype) * LN2 + 2 * s * series(s * s, ATANH[x.dtype])
    t = -nu * log_x
    k = torch.floor(t * INV_LN2 + 0.5)
    r = (t - k * LN2_HI[x.dtype]) - k * LN2_LO[x.dtype]
    return series(r, EXP[x.dtype]) * pow2(k, x.dtype)


def voxel_strain(share: Tensor, strain: Tensor) -> Tensor:
    """[3, X+1, Y+1, Z+1, B] each voxel's strain per axis from the link strains
    ``strain`` [3, X, Y, Z, B] (its -axis link's share, then its +axis link's)."""
    grid = tuple(strain.shape[1:4])
    shape = (3, *share.shape[2:])
    on_neg = torch.zeros(shape, dtype=strain.dtype, device=strain.device)
    on_pos = torch.zeros_like(on_neg)
    for d in range(3):
        neighbour(on_neg[d], d, grid)[:] = strain[d]  # the link ending at the voxel
        own(on_pos[d], grid)[:] = strain[d]  # the link starting there
    return share[0] * on_neg + share[1] * on_pos


def link_ends(field: Tensor) -> tuple[Tensor, Tensor]:
    """A per-voxel, per-axis field [3, X+1, Y+1, Z+1, B] at each link's two ends: axis d's
    component at its -axis voxel and at its +axis voxel, each [3, X, Y, Z, B]."""
    grid = tuple(s - 1 for s in field.shape[1:4])
    return own(field, grid), torch.stack([neighbour(field[d], d, grid) for d in range(3)])


def transverse(strain: Tensor, tension: Tensor, nu: float) -> tuple[Tensor, Tensor]:
    """Per voxel and link axis d, the sum S of its Poisson strains across d and its
    cross-section over L^2, (1 + p') (1 + p''): each [3, X+1, Y+1, Z+1, B].

    Args:
        strain: [3, X+1, Y+1, Z+1, B] the voxels' strains per axis (voxel_strain).
        tension: [3, X+1, Y+1, Z+1, B] bool, the axes in tension (strain_weights).
    """
    t = tension.to(strain.dtype)
    pulled = (t[0] * strain[0] + t[1] * strain[1]) + t[2] * strain[2]
    free = pow_neg(1 + pulled, nu) - 1
    p = torch.where(tension, strain, free)
    across = torch.stack([p[1] + p[2], p[0] + p[2], p[0] + p[1]])
    area = torch.stack([(1 + p[1]) * (1 + p[2]), (1 + p[0]) * (1 + p[2]),
                        (1 + p[0]) * (1 + p[1])])
    return across, area
