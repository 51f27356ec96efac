"""The beam model against textbook mechanics: free fall, Euler-Bernoulli, Hooke, torsion."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import PRESETS, L, block, robots, vacuum
from torchsoft.physics.beam import quaternion as qt
from torchsoft.physics.beam.links import LinkTerms, link_forces, rest_history
from torchsoft.physics.beam.model import BeamModel

E, RHO = 5e6, 1e6
EI = E * L**4 / 12
M = RHO * L**3


def beam_vacuum(preset: str = "vx1", **changes) -> ts.SimConfig:
    return vacuum(preset, model="beam", self_collision=False, **changes)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_free_fall_matches_symplectic_euler_and_half_g_t_squared(preset):
    g, duration = 9.81, 0.5
    cfg = beam_vacuum(preset, gravity=(0.0, 0.0, -g), settle_time=0.0, cycles=1.0)
    res = ts.simulate(robots(block(1, 1, 1), frequency=1 / duration), cfg)
    n, dt = int(res.steps[0]), float(res.dt[0])
    drop = float(res.displacement[0, 2]) * L
    assert drop == pytest.approx(-g * dt * dt * n * (n + 1) / 2, rel=1e-9)
    assert drop == pytest.approx(-0.5 * g * (n * dt) ** 2, rel=2.0 / n)
    assert n * dt == pytest.approx(duration, abs=dt)


def test_time_step_is_voxelyze_recommended_step_times_the_fraction():
    # VX2: one radian of the stiffest axial mode, with E_hat = E / ((1 - 2 nu)(1 + nu)).
    res = ts.simulate(robots(block(2, 1, 1)), ts.SimConfig.voxelyze2(cycles=0.0,
                                                                     settle_time=0.0))
    e_hat = E / ((1 - 0.7) * 1.35)
    assert float(res.dt[0]) == pytest.approx(0.9 / (2 * math.pi * math.sqrt(e_hat * L / M)),
                                             rel=1e-6)
    assert float(res.dt[0]) == pytest.approx(4.08e-4, abs=0.005e-4)


def test_vx1_time_step_is_from_each_robots_stiffest_link_without_e_hat():
    # VX1 (CVX_Sim::CalcMaxDt without volume effects): 0.9 / (2 pi sqrt(E L / m)) of the
    # stiffest link, E its series modulus 2 E_a E_b / (E_a + E_b): 6.41e-4 s for soft
    # tissue at the paper's settings; a hard voxel among soft ones links with ~2 E; two
    # hard voxels side by side link with E_hard = 100 E, a 10x shorter step.
    soft = block(3, 2, 1)
    lone_hard, hard_pair = soft.clone(), soft.clone()
    lone_hard[1, 0, 0] = 3
    hard_pair[1, :, 0] = 3
    res = ts.simulate(robots(torch.stack([soft, lone_hard, hard_pair])),
                      ts.SimConfig(cycles=0.0, settle_time=0.0))
    Eh = 100 * E
    for b, modulus in enumerate((E, 2 * E * Eh / (E + Eh), Eh)):
        assert float(res.dt[b]) == pytest.approx(
            0.9 / (2 * math.pi * math.sqrt(modulus * L / M)), rel=1e-6), b
    assert float(res.dt[0]) == pytest.approx(6.41e-4, abs=0.005e-4)
    assert float(res.dt[0] / res.dt[2]) == pytest.approx(10.0, rel=1e-6)


def cantilever_tip(free: int, g: float, settle: float, preset: str = "vx1") -> float:
    """Static sag of the tip voxel's centre of a one-voxel bar whose first voxel is clamped."""
    material = block(free + 1, 1, 1)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[0] = True
    cfg = beam_vacuum(preset, gravity=(0.0, 0.0, -g), internal_damping=1.0,
                      global_damping=0.05, settle_time=settle, cycles=0.0)
    res = ts.simulate(robots(material, fixed=fixed), cfg)
    return float(L / 2 - res.voxel_centers[0, -1, 0, 0, 2])


def euler_bernoulli_tip(free: int, g: float, clamp_offset: float) -> float:
    """Tip deflection of an Euler-Bernoulli cantilever loaded by each voxel's weight at its
    centre, clamped ``clamp_offset`` voxels beyond the clamped voxel's centre (0: at the
    centre, 0.5: at its face)."""
    w = M * g
    ell = (free - clamp_offset) * L
    return sum(w * a * a * (3 * ell - a) / (6 * EI)
               for a in ((i - clamp_offset) * L for i in range(1, free + 1)))


@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("free", [1, 3])
def test_cantilever_matches_euler_bernoulli_from_the_clamped_voxel_centre(free, preset):
    # Beam elements between voxel centres carry exact Euler-Bernoulli bending, so the
    # statics against a clamp at the clamped voxel's centre are exact (Voxelyze: 1.00);
    # against a clamp at its face the bar looks softer, by ((n)/(n - 1/2))^3 roughly.
    # VX1 settles more slowly: its link damping 2 zeta sqrt(m) / dt is 1.57x weaker at its
    # longer step and its rotational damping 10x stronger, which leaves the 3-voxel bar at
    # 0.974 of its sag after 0.8 s (0.9993 after 1.6 s, 0.99997 after 3 s).
    g = 0.05
    tip = cantilever_tip(free, g, settle=1.6 if preset == "vx1" else 0.8, preset=preset)
    assert tip / euler_bernoulli_tip(free, g, 0.0) == pytest.approx(1.0, abs=0.005)
    assert tip / euler_bernoulli_tip(free, g, 0.5) > 1.5


def voxelyze_column_drop(free: int, g: float, nu: float | None) -> float:
    """Static shortening of a vertical one-voxel column of ``free`` voxels on a clamped
    base voxel, by plain loops: link j (from the bottom) carries the weight of the
    free - j voxels above it. nu None: Hooke, each link shortens by F L / (E L^2). Else
    Voxelyze's volumetric stress (volume.py) solved by fixed-point iteration: voxel i's z
    strain is its links' mean, in tension for the clamped base and the inner voxels, not
    for the top one; its x and y (no links) take (1 + pulled)^-nu - 1."""
    loads = [(free - j) * M * g for j in range(free)]
    eps = [-f / (E * L * L) for f in loads]
    if nu is None:
        return -sum(eps) * L
    e_hat = 1 / ((1 - 2 * nu) * (1 + nu))
    for _ in range(100):
        strain_z = [eps[0]] + [(eps[i - 1] + eps[i]) / 2 for i in range(1, free)] + [eps[-1]]
        pulled = [z if i < free else 0.0 for i, z in enumerate(strain_z)]
        side = [(1 + p) ** -nu - 1 for p in pulled]  # x and y of every voxel
        across = [2 * p for p in side]
        area = [(1 + p) ** 2 for p in side]
        eps = [((-loads[j] / (E * L * L * e_hat * (area[j] + area[j + 1]) / 2))
                - nu * (across[j] + across[j + 1]) / 2) / (1 - nu) for j in range(free)]
    return -sum(eps) * L


def test_column_under_self_weight_shortens_as_hooke_says_or_as_voxelyze_with_poisson():
    # A vertical one-voxel column on a clamped base voxel. Without the volumetric stress
    # each link shortens by F L / (E A). With it, to first order the same for the inner
    # links (E_hat (1 - nu - 2 nu^2) = E), but the top link, whose top voxel is free on
    # all three axes, is stiffer: the column shortens ~1% less. The ratio of the two runs
    # cancels what both share (the settle's residue).
    free, g, nu = 6, 0.5, 0.35
    material = block(1, 1, free + 1)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[:, :, 0] = True
    drop = {}
    # Hooke under VX1 (E L e: at rest size the same as E A e / L0) and VX2 without its
    # volumetric stress; Voxelyze's Poisson stress under VX2
    for run, (preset, volumetric) in {"vx1": ("vx1", False), "vx2": ("vx2", False),
                                      "poisson": ("vx2", True)}.items():
        cfg = beam_vacuum(preset, gravity=(0.0, 0.0, -g), internal_damping=1.0,
                          global_damping=0.05, settle_time=0.3, cycles=0.0,
                          volumetric=volumetric, poisson_ratio=nu)
        res = ts.simulate(robots(material, fixed=fixed), cfg)
        drop[run] = (free + 0.5) * L - float(res.voxel_centers[0, 0, 0, -1, 2])
    hooke = M * g * L / (E * L * L) * free * (free + 1) / 2
    assert voxelyze_column_drop(free, g, None) == pytest.approx(hooke, rel=1e-12)
    assert drop["vx1"] == pytest.approx(hooke, rel=0.005)
    assert drop["vx2"] == pytest.approx(hooke, rel=0.005)
    expected = voxelyze_column_drop(free, g, nu)
    assert expected < 0.995 * hooke
    assert drop["poisson"] / drop["vx2"] == pytest.approx(expected / hooke, abs=5e-4)


@pytest.mark.parametrize("preset", list(PRESETS))
def test_torsion_of_a_one_voxel_bar_oscillates_with_gj_over_l(preset):
    # A voxel twisted about its link to a clamped voxel rings at omega^2 = (GJ/L) / I,
    # GJ/L = E L^3 / (12 (1 + nu)) (J = L^4/6) and I = m L^2 / 6 (VX1's first-order
    # orientation update and VX2's exact one alike).
    material = block(2, 1, 1)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[0] = True
    cfg = beam_vacuum(preset, settle_time=1.0, cycles=0.0)
    model = BeamModel.build(robots(material, fixed=fixed), cfg)
    state = model.rest_state()
    twist = 0.01
    q = state.q.clone()
    q[0, 1, 0, 0], q[1, 1, 0, 0] = math.cos(twist / 2), math.sin(twist / 2)
    state = dataclasses.replace(state, q=q)
    frozen = torch.zeros(1, dtype=torch.bool)
    angles = []
    for k in range(400):
        state = model.advance(state, frozen, k, 1)
        angles.append(2 * math.atan2(float(state.q[1, 1, 0, 0]), float(state.q[0, 1, 0, 0])))
    a = torch.tensor(angles)
    s = torch.sign(a)
    up = torch.nonzero((s[:-1] < 0) & (s[1:] >= 0)).flatten()
    period = float(up[-1] - up[0]) / (len(up) - 1) * float(model.dt[0])
    gj_over_l = E * L**3 / (12 * 1.35)
    expected = 2 * math.pi / math.sqrt(gj_over_l / (M * L * L / 6))
    assert period == pytest.approx(expected, rel=0.01)
    assert float(a.abs().max()) == pytest.approx(twist, rel=1e-3)  # undamped


@pytest.mark.parametrize("vx1", [True, False])
def test_a_rigid_quarter_turn_gives_no_internal_force(vx1):
    material = torch.zeros(3, 3, 2, dtype=torch.long)
    material[:, 0, 0] = 1
    material[0, :, 0] = 2
    material[0, 0, 1] = 1
    cfg = ts.SimConfig(model="beam", dtype="float64", floor=False)
    model = BeamModel.build(robots(material), cfg)
    state = model.rest_state()
    # Turn the whole body 90 degrees about an oblique axis through a point.
    axis = torch.tensor([1.0, 2.0, 2.0], dtype=torch.float64) / 3.0
    half = math.pi / 4
    turn = torch.cat([torch.tensor([math.cos(half)], dtype=torch.float64), axis * math.sin(half)])
    turn = turn.view(4, 1, 1, 1, 1)
    x = qt.rotate(turn, state.x - 0.013) + 0.013
    q = qt.multiply(turn, state.q)
    size = torch.ones_like(state.x[0])
    f_a, m_a, f_b, m_b, _, strain = link_forces(model.body, LinkTerms.of(L, 0.35), x, q, size,
                                                rest_history(model.body), L, None, vx1)
    scale = E * L * L * 1e-12  # a force of E A times a strain of 1e-12
    for force in (f_a, f_b):
        assert float(force.abs().max()) < scale
    for moment in (m_a, m_b):
        assert float(moment.abs().max()) < scale * L
    assert float(strain.abs().max()) < 1e-12
