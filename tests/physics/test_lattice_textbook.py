"""The corner-node lattice against textbook mechanics: free fall, waves, Hooke, beams, Coulomb."""

from __future__ import annotations

import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import L, block, robots, vacuum

E, RHO = 5e6, 1e6


def hanging_bar(width: int, free: int) -> ts.Robots:
    """A vertical bar whose top voxel layer is clamped; ``free`` voxels hang below it."""
    material = block(width, width, free + 1)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[:, :, -1] = True
    return robots(material, fixed=fixed)


def test_free_fall_matches_symplectic_euler_and_half_g_t_squared():
    g, duration = 9.81, 0.5
    cfg = vacuum(model="lattice", gravity=(0.0, 0.0, -g), settle_time=0.0, cycles=1.0)
    res = ts.simulate(robots(block(1, 1, 1), frequency=1 / duration), cfg)
    n, dt = int(res.steps[0]), float(res.dt[0])
    drop = float(res.displacement[0, 2]) * L
    assert drop == pytest.approx(-g * dt * dt * n * (n + 1) / 2, rel=1e-9)
    assert drop == pytest.approx(-0.5 * g * (n * dt) ** 2, rel=2.0 / n)
    assert abs(float(res.displacement[0, 0])) < 1e-12
    assert n * dt == pytest.approx(duration, abs=dt)


def test_bar_axial_vibration_period_is_four_lengths_over_wave_speed():
    # A gravity step load sets a clamped-free bar ringing at f = c / (4 l), c = sqrt(E/rho).
    free = 10
    cfg = vacuum(model="lattice", gravity=(0.0, 0.0, -0.5), settle_time=1.0, cycles=0.0)
    res = ts.simulate(hanging_bar(1, free), cfg, record_every=1)
    tip = res.trace.nodes[:, 0, :, :, 0, 2].mean((1, 2))  # [F]
    t = res.trace.time[:, 0]
    mid = 0.5 * (tip.max() + tip.min())
    s = torch.sign(tip - mid)
    up = torch.nonzero((s[:-1] < 0) & (s[1:] >= 0)).flatten()
    assert len(up) >= 4
    period = float((t[up[-1]] - t[up[0]]) / (len(up) - 1))
    expected = 4 * free * L / math.sqrt(E / RHO)
    assert period == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("width", [1, 2])
def test_effective_modulus_from_a_bar_hanging_under_its_own_weight(width):
    # Tip extension of a bar of length l under its own weight: rho g l^2 / (2 E).
    free, g = 16, 0.01
    cfg = vacuum(model="lattice", gravity=(0.0, 0.0, -g), internal_damping=1.0, global_damping=0.02,
                 settle_time=2.5, cycles=0.0)
    res = ts.simulate(hanging_bar(width, free), cfg)
    tip = res.voxel_centers[0, :, :, 0, 2].mean()
    extension = float(0.5 * L - tip)  # tip voxel centre rests at z = L/2
    y = free * L - 0.5 * L  # distance of the tip voxel centre from the clamp
    expected = RHO * g * (free * L * y - y * y / 2) / E
    assert extension == pytest.approx(expected, rel=0.015)


def cantilever_tip_deflection(length: int, thick: int, g: float) -> float:
    """Static tip deflection of a horizontal beam clamped at x = 0 (one clamped layer)."""
    material = block(length + 1, thick, thick)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[0] = True
    omega1 = 3.52 * math.sqrt(E * (thick * L) ** 2 / 12 / RHO) / (length * L) ** 2
    omega_ref = math.sqrt(E * L / (RHO * L**3))
    cfg = vacuum(model="lattice", gravity=(0.0, 0.0, -g), internal_damping=1.0,
                 global_damping=1.2 * omega1 / omega_ref, settle_time=12.0 / omega1, cycles=0.0)
    res = ts.simulate(robots(material, fixed=fixed), cfg)
    tip = res.voxel_centers[0, -1, :, :, 2].mean()
    return float(thick * L / 2 - tip)


def euler_bernoulli(length: int, thick: int, g: float) -> float:
    """q l^4 / (8 E I) for a square section, measured at the tip voxel's centre."""
    a = thick * L
    q = RHO * a * a * g
    ell = length * L  # clamp face to the beam end; the tip voxel centre is L/2 short
    x = ell - 0.5 * L
    EI = E * a**4 / 12
    return q * x * x * (6 * ell * ell - 4 * ell * x + x * x) / (24 * EI)


def test_cantilever_three_voxels_thick_matches_euler_bernoulli():
    g = 0.05
    stiffness = cantilever_tip_deflection(12, 3, g) / euler_bernoulli(12, 3, g)
    # The corner lattice is slightly stiff in bending (SPEC: 0.88 of Euler-Bernoulli).
    assert 0.85 <= stiffness <= 1.0, stiffness


def test_one_voxel_limb_bends_like_a_beam():
    # A one-voxel limb follows Euler-Bernoulli's length^4 law (shear alone would give
    # length^2) and is about twice as stiff, because its stiffness sits at the corners.
    g = 0.01
    short = cantilever_tip_deflection(6, 1, g) / euler_bernoulli(6, 1, g)
    long_ = cantilever_tip_deflection(9, 1, g) / euler_bernoulli(9, 1, g)
    assert long_ / short == pytest.approx(1.0, abs=0.05)
    assert 0.4 <= long_ <= 0.6, long_


def slope_world(angle_deg: float, **changes) -> ts.SimConfig:
    """Gravity tilted by ``angle`` about y: the floor becomes a slope down +x."""
    a = math.radians(angle_deg)
    g = 9.81
    base = dict(model="lattice",
                gravity=(g * math.sin(a), 0.0, -g * math.cos(a)), global_damping=0.0,
                dtype="float64", backend="eager", fitness="x")
    base.update(changes)
    return ts.SimConfig(model="lattice", **base)


def test_static_friction_holds_a_block_on_a_gentle_slope():
    # tan = 0.6 lies between mu_d = 0.5 and mu_s = 1: only static friction can hold it.
    # The block lands on the slope from rest, so it is damped well enough (zeta = 2) that
    # its landing overshoot does not break contact.
    angle = math.degrees(math.atan(0.6))
    cfg = slope_world(angle, settle_time=0.2, cycles=1.0, internal_damping=2.0)
    res = ts.simulate(robots(block(3, 3, 1), frequency=2.0), cfg)
    assert abs(float(res.fitness[0])) < 1e-4
    # The same block slides once static friction is below tan(angle).
    slip = ts.simulate(robots(block(3, 3, 1), frequency=2.0),
                       cfg.replace(static_friction=0.5, kinetic_friction=0.5))
    assert float(slip.fitness[0]) > 1.0


def test_kinetic_sliding_on_a_steep_slope_follows_coulomb():
    a = math.atan(1.5)  # tan = 1.5 > mu_s = 1
    cfg = slope_world(math.degrees(a), settle_time=0.0, cycles=1.0)
    res = ts.simulate(robots(block(3, 3, 1), frequency=2.0), cfg, record_every=10)
    com_x = res.trace.voxel_centers()[:, 0, ..., 0].flatten(1).mean(1)
    t = res.trace.time[:, 0]
    late = t > 0.1  # after the contact transient
    coeffs = torch.linalg.lstsq(torch.stack([t[late] ** 2, t[late], torch.ones_like(t[late])], 1),
                                com_x[late, None]).solution.flatten()
    accel = 2 * float(coeffs[0])
    expected = 9.81 * (math.sin(a) - 0.5 * math.cos(a))
    assert accel == pytest.approx(expected, rel=0.02)


def test_muscle_voxels_reach_plus_minus_amplitude_in_size():
    material = block(3, 1, 1, code=2)
    cfg = ts.SimConfig(model="lattice",
                       floor=False, gravity=(0.0, 0.0, 0.0), dtype="float64", backend="eager",
                       settle_time=0.1, cycles=3.0)
    res = ts.simulate(robots(material, frequency=5.0), cfg, record_every=2)
    centers = res.trace.voxel_centers()[:, 0, :, 0, 0, 0]  # x of the 3 voxels, [F]
    size = (centers[:, 2] - centers[:, 0]) / (2 * L)
    t = res.trace.time[:, 0]
    settling = t < 0.1
    assert float((size[settling] - 1).abs().max()) < 1e-9
    assert float(size.max()) == pytest.approx(1.14, abs=0.004)
    assert float(size.min()) == pytest.approx(0.86, abs=0.004)
