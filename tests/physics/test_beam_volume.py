"""The volumetric (Poisson) stress (volume.py) against plain loops over Voxelyze's rules."""

from __future__ import annotations

import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import random_robots
from torchsoft.physics.beam import volume
from torchsoft.physics.beam.body import build_body

NU = 0.35
STEPS = ((1, 0, 0), (0, 1, 0), (0, 0, 1))


def reference_transverse(material, fixed, strain, E_soft, E_hard, nu):
    """Per voxel and axis: (sum of the Poisson strains across the axis, cross-section over
    L^2), by loops over CVX_Voxel::strain(true), transverseStrainSum and transverseArea;
    strain[d][i][j][k] is the link from cell (i, j, k) along axis d."""
    X, Y, Z = material.shape

    def E_of(c):
        m = int(material[c])
        return 0.0 if m == 0 else (E_hard if m == 3 else E_soft)

    def inside(c):
        return all(0 <= c[a] < n for a, n in enumerate((X, Y, Z))) and material[c] > 0

    out = {}
    for c in ((i, j, k) for i in range(X) for j in range(Y) for k in range(Z)):
        if not material[c]:
            continue
        s, bonds = [0.0, 0.0, 0.0], [0, 0, 0]
        for d, step in enumerate(STEPS):
            lo = tuple(c[a] - step[a] for a in range(3))
            hi = tuple(c[a] + step[a] for a in range(3))
            if inside(lo):  # c is that link's + end: 2 eps r / (1 + r), r = E_c / E_lo
                r = E_of(c) / E_of(lo)
                s[d] += 2 * float(strain[d][lo]) * r / (1 + r)
                bonds[d] += 1
            if inside(hi):  # c is its - end: 2 eps / (1 + r), r = E_hi / E_c
                r = E_of(hi) / E_of(c)
                s[d] += 2 * float(strain[d][c]) / (1 + r)
                bonds[d] += 1
        tension = [b == 2 or (bool(fixed[c]) and b == 1) for b in bonds]
        s = [v / 2 if b == 2 else v for v, b in zip(s, bonds, strict=True)]
        if not all(tension):
            pulled = sum(v for v, t in zip(s, tension, strict=True) if t)
            free = (1 + pulled) ** -nu - 1
            s = [v if t else free for v, t in zip(s, tension, strict=True)]
        for d in range(3):
            a, b = [s[e] for e in range(3) if e != d]
            out[c, d] = (a + b, (1 + a) * (1 + b))
    return out


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_transverse_terms_equal_plain_loops_over_voxelyzes_rules(dtype):
    bots = random_robots(3, (4, 3, 3), seed=5, fill=0.7)
    material = bots.material.clone()
    material[0, 1, 1, 1] = 3  # a hard voxel: unequal shares of its links' strains
    material[1, 0, :, 0] = torch.where(material[1, 0, :, 0] > 0, 3, 0)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[:, 0, 0, :] = material[:, 0, 0, :] > 0
    bots = ts.Robots(material=material, phase=bots.phase, frequency=bots.frequency, fixed=fixed)
    cfg = ts.SimConfig(dtype="float64" if dtype == torch.float64 else "float32")
    body = build_body(bots, cfg)
    X, Y, Z = body.grid
    gen = torch.Generator().manual_seed(3)
    strain = (0.2 * torch.rand((3, X, Y, Z, 3), generator=gen, dtype=torch.float64) - 0.1)
    strain = torch.where(body.link_mask, strain, 0.0)
    shared = volume.voxel_strain(body.strain_share, strain.to(dtype))
    across, area = volume.transverse(shared, body.tension, NU)
    tol = 1e-5 if dtype == torch.float32 else 1e-12
    checked = hard = 0
    for b in range(3):
        ref = reference_transverse(material[b], fixed[b], strain[..., b], cfg.youngs_modulus,
                                   cfg.hard_modulus, NU)
        for ((i, j, k), d), (want_across, want_area) in ref.items():
            assert float(across[d, i, j, k, b]) == pytest.approx(want_across, abs=tol)
            assert float(area[d, i, j, k, b]) == pytest.approx(want_area, abs=tol)
            checked += 1
            hard += int(material[b, i, j, k]) == 3
    assert checked > 100 and hard > 0
    assert float(across.abs().max()) > 0.01  # the strains were not all zero


def test_pow_neg_is_a_few_ulp_from_the_power_and_exact_at_one():
    for dtype in (torch.float32, torch.float64):
        x = torch.cat([torch.logspace(-5, 5, 20001, dtype=torch.float64),
                       torch.linspace(0.5, 1.5, 20001, dtype=torch.float64)]).to(dtype)
        for nu in (0.1, 0.35, 0.49):
            got = volume.pow_neg(x, nu).double()
            want = x.double() ** -nu
            assert float(((got - want) / want).abs().max()) < 8 * torch.finfo(dtype).eps
        assert float(volume.pow_neg(torch.ones(3, dtype=dtype), 0.35)[0]) == 1.0
        # a voxel compressed to nothing (or worse) gets the clamp's finite value
        worst = volume.pow_neg(torch.tensor([0.0, -1.0], dtype=dtype), 0.35)
        assert torch.isfinite(worst).all()
        assert float(worst[0]) == pytest.approx(volume.POW_MIN ** -0.35, rel=1e-6)


def test_without_poisson_the_volumetric_stress_is_the_plain_one():
    # nu = 0: E_hat = E, and every transverse term vanishes, as in Voxelyze (VX2, the only
    # physics with the volumetric stress)
    bots = random_robots(3, (3, 3, 3), seed=8, fill=0.8)
    vx2 = ts.SimConfig.voxelyze2
    base = dict(model="beam", dtype="float64", cycles=1.0, settle_time=0.05, poisson_ratio=0.0)
    on = ts.simulate(bots, vx2(volumetric=True, **base)).fitness
    off = ts.simulate(bots, vx2(volumetric=False, **base)).fitness
    torch.testing.assert_close(on, off, rtol=1e-9, atol=1e-12)
    with_nu = ts.simulate(bots, vx2(volumetric=True, **{**base, "poisson_ratio": NU}))
    without = ts.simulate(bots, vx2(volumetric=False, **{**base, "poisson_ratio": NU}))
    assert not torch.allclose(with_nu.fitness, without.fitness, rtol=1e-3)
    assert math.isfinite(float(with_nu.fitness.sum()))


def test_volumetric_must_be_a_bool_and_is_vx2s():
    with pytest.raises(ValueError, match="volumetric: must be True or False"):
        ts.SimConfig(volumetric="yes")
    with pytest.raises(ValueError, match="^volumetric: True is the Voxelyze library's"):
        ts.SimConfig(volumetric=True)  # VX1 (the default) has no volumetric stress
    assert ts.SimConfig.voxelyze2().volumetric and not ts.SimConfig().volumetric
    assert ts.SimConfig(model="lattice", volumetric=True).volumetric
