"""The beam model's conservation laws and invariances, Coulomb friction and containment."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import PRESETS, L, block, random_robots, robots, vacuum
from torchsoft.physics.beam.energy import energy
from torchsoft.physics.beam.model import BeamModel


@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_robot_gives_the_same_result_alone_and_in_a_batch_bit_for_bit(preset):
    bots = random_robots(4, (3, 3, 3), seed=2, fill=0.8)
    cfg = PRESETS[preset](model="beam", settle_time=0.05, cycles=1.0)
    together = ts.simulate(bots, cfg)
    assert not together.diverged.any()
    assert len(set(together.steps.tolist())) > 1  # each robot's own frequency sets its end
    for b in (0, 3):
        alone = ts.simulate(bots[b], cfg)
        assert torch.equal(alone.fitness, together.fitness[b:b + 1])
        assert torch.equal(alone.voxel_centers.nan_to_num(), together.voxel_centers[b:b + 1]
                           .nan_to_num())


@pytest.mark.parametrize("preset", list(PRESETS))
def test_actuated_robot_in_vacuum_does_not_self_propel(preset):
    bots = random_robots(2, (3, 3, 3), seed=3, fill=0.9)
    cfg = PRESETS[preset](model="beam", floor=False, gravity=(0.0, 0.0, 0.0), dtype="float64",
                          settle_time=0.02, cycles=2.0)
    res = ts.simulate(bots, cfg, record_every=25)
    assert not res.diverged.any()
    centers = res.trace.voxel_centers()
    assert float((centers - centers[:1]).abs().nan_to_num().amax()) > 0.02 * L  # it moves
    assert float(res.displacement.abs().max()) < 1e-9  # its centre of mass does not


# (preset, step): each physics at the VX2 step, and VX1 at its own, 1.57x longer one.
ENERGY_RUNS = [("vx2", "vx2"), ("vx1", "vx2"), ("vx1", "vx1")]


@pytest.mark.parametrize("floor", [False, True])
@pytest.mark.parametrize(("preset", "step"), ENERGY_RUNS)
def test_energy_is_conserved_without_damping(floor, preset, step):
    bots = random_robots(2, (3, 3, 2), seed=5, fill=0.9)
    # The beam elements' energy (energy.py); Voxelyze's volumetric stress, which reads
    # the previous step's transverse strains, is no energy's gradient, so it is off.
    world = dict(model="beam", self_collision=False, volumetric=False, floor=floor,
                 static_friction=0.0, kinetic_friction=0.0,
                 gravity=(0.0, 0.0, -9.81 if floor else 0.0),
                 dt_fraction=0.5 if floor else 0.9, settle_time=1.0, cycles=0.0)
    dt_vx2 = float(BeamModel.build(bots, vacuum("vx2", **world)).dt[0])
    cfg = vacuum(preset, **world)
    if step != preset:
        cfg = cfg.replace(dt=dt_vx2)
    model = BeamModel.build(bots, cfg)
    state = model.rest_state()
    g = torch.Generator().manual_seed(0)
    movable = model.body.movable
    state = dataclasses.replace(
        state, x=state.x + torch.tensor([0.0, 0.0, 0.1 * L], dtype=torch.float64)
        .view(3, 1, 1, 1, 1) * movable,
        v=0.05 * torch.randn(state.v.shape, generator=g, dtype=torch.float64) * movable,
        w=5.0 * torch.randn(state.w.shape, generator=g, dtype=torch.float64) * movable)
    frozen = torch.zeros(2, dtype=torch.bool)
    e0 = energy(model.body, state, cfg)
    series = []
    for k in range(0, 1500, 10):
        state = model.advance(state, frozen, k, 10)
        series.append(energy(model.body, state, cfg))
    e = torch.stack(series)
    # The link forces are the gradient of this energy to first order in the chord angles
    # (b2 against 3 b3 / |d|), so it swings by a few per cent; what must not happen is a
    # drift. Symplectic Euler conserves a shadow energy H + O(dt), so the bounds scale with
    # the step: at the VX2 step both physics swing alike (without the floor 0.044 of e0,
    # drift 0.011; with it 0.007 and 0.006), VX1 at its own step 1.57x longer by 1.6x
    # (0.072 and 0.018; 0.014 and 0.010).
    scale = float(model.dt[0]) / dt_vx2
    # VX1's step is longer by sqrt(E_hat / E) = 1 / sqrt((1 - 2 nu)(1 + nu))
    assert scale == pytest.approx(1.0 if step == "vx2" else (0.3 * 1.35) ** -0.5, rel=1e-9)
    drift = (e[-30:].mean(0) - e[:30].mean(0)).abs() / e0
    assert float(drift.max()) < 0.02 * scale
    assert float(((e - e0).abs().amax(0) / e0).max()) < 0.06 * scale


@pytest.mark.parametrize("preset", list(PRESETS))
def test_momentum_of_a_free_body_is_conserved_with_internal_damping(preset):
    bots = random_robots(1, (3, 3, 3), seed=8, fill=0.9)
    cfg = PRESETS[preset](model="beam", floor=False, gravity=(0.0, 0.0, 0.0),
                          global_damping=0.0, dtype="float64", settle_time=1.0, cycles=0.0)
    model = BeamModel.build(bots, cfg)
    g = torch.Generator().manual_seed(1)
    state = model.rest_state()
    state = dataclasses.replace(state, v=0.1 * torch.randn(state.v.shape, generator=g,
                                                           dtype=torch.float64)
                                * model.body.movable)
    p0 = state.v.flatten(1, 3).sum(1)
    state = model.advance(state, torch.zeros(1, dtype=torch.bool), 0, 300)
    assert torch.allclose(state.v.flatten(1, 3).sum(1), p0, atol=1e-12)


def slope(angle_deg: float, preset: str = "vx1", **changes) -> ts.SimConfig:
    """Gravity tilted by ``angle`` about y: the floor becomes a slope down +x."""
    a = math.radians(angle_deg)
    base = dict(model="beam", gravity=(9.81 * math.sin(a), 0.0, -9.81 * math.cos(a)),
                global_damping=0.0, dtype="float64", fitness="x", settle_time=0.0)
    base.update(changes)
    return PRESETS[preset](**base)


def sunk(model: BeamModel, state, angle_deg: float):
    """The state lowered by the floor's equilibrium depth m g cos / k_floor."""
    depth = 1.0 * 9.81 * math.cos(math.radians(angle_deg)) / (2 * 5e6 * L)
    return dataclasses.replace(state, x=state.x - torch.tensor([0.0, 0.0, depth],
                                                               dtype=torch.float64)
                               .view(3, 1, 1, 1, 1))


@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_block_on_a_30_degree_slope_holds_once_the_floor_bears_it(preset):
    # tan 30 = 0.577 lies between mu_k = 0.5 and mu_s = 1: static friction holds a 3x3x1
    # block for 0.2 s, not a voxel moving (the default damping, the paper's friction).
    cfg = PRESETS[preset](gravity=(9.81 * 0.5, 0.0, -9.81 * math.cos(math.radians(30))),
                          static_friction=1.0, kinetic_friction=0.5, dtype="float64",
                          settle_time=0.2, cycles=0.0)
    model = BeamModel.build(robots(block(3, 3, 1)), cfg)
    state = sunk(model, model.rest_state(), 30)
    x0 = state.x.clone()
    steps = round(0.2 / float(model.dt[0]))
    state = model.advance(state, torch.zeros(1, dtype=torch.bool), 0, steps)
    present = model.body.present
    assert float((state.x - x0)[:, present].abs().max()) < 1e-9 * L  # measured: 0.0
    assert bool(state.static[present].all())


@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_block_set_down_at_zero_penetration_on_that_slope_slides_as_in_voxelyze(preset):
    # Both Voxelyzes start a body just touching the floor (penetration 0), where it bears
    # no load: VX1 (CVXS_Voxel::CalcFloorEffect) applies friction only at penetration > 0,
    # VX2 breaks static friction when |F_xy| > mu_s N = 0. The first step slides, and from
    # then on only kinetic friction acts (mu_k < tan 30), which stops a voxel only when
    # mu_k N dt >= m |v|: the block slides down, 1.20 L in 0.2 s under VX1, 1.19 L under
    # VX2, about the kinetic 1/2 g (sin - mu_k cos) t^2 = 1.31 L less the global damping.
    cfg = PRESETS[preset](gravity=(9.81 * 0.5, 0.0, -9.81 * math.cos(math.radians(30))),
                          static_friction=1.0, kinetic_friction=0.5, dtype="float64",
                          settle_time=0.2, cycles=0.0)
    model = BeamModel.build(robots(block(3, 3, 1)), cfg)
    state = model.rest_state()
    x0 = state.x.clone()
    state = model.advance(state, torch.zeros(1, dtype=torch.bool), 0,
                          round(0.2 / float(model.dt[0])))
    slid = (state.x - x0)[0, model.body.present]
    assert 1.0 * L < float(slid.min()) <= float(slid.max()) < 1.31 * L


@pytest.mark.parametrize("preset", list(PRESETS))
def test_coulomb_incline_sticks_below_mu_s_and_slides_with_mu_k(preset):
    # tan = 0.6 lies between mu_d = 0.5 and mu_s = 1: only static friction can hold the
    # block. It starts sunk to its equilibrium depth m g cos / k_floor, so that the floor
    # already bears it (from depth 0, as Voxelyze starts a robot, the first steps have no
    # normal force, static friction breaks at once, and mu_d < tan cannot stop it).
    a = math.atan(0.6)
    cfg = slope(math.degrees(a), preset, cycles=0.5)
    model = BeamModel.build(robots(block(2, 2, 1), frequency=2.0), cfg)
    state = sunk(model, model.rest_state(), math.degrees(a))
    x0 = state.x.clone()
    state = model.advance(state, torch.zeros(1, dtype=torch.bool), 0, 500)
    assert float((state.x - x0)[0].abs().max()) < 1e-9 * L
    assert bool(state.static[:2, :2, :1].all())
    # tan = 1.5 > mu_s: it slides with a = g (sin - mu_k cos).
    a = math.atan(1.5)
    res = ts.simulate(robots(block(2, 2, 1), frequency=2.0),
                      slope(math.degrees(a), preset, cycles=0.6), record_every=10)
    com_x = res.trace.voxel_centers()[:, 0, ..., 0].flatten(1).mean(1)
    t = res.trace.time[:, 0]
    late = t > 0.05
    fit = torch.linalg.lstsq(torch.stack([t[late] ** 2, t[late], torch.ones_like(t[late])], 1),
                             com_x[late, None]).solution.flatten()
    assert 2 * float(fit[0]) == pytest.approx(9.81 * (math.sin(a) - 0.5 * math.cos(a)), rel=0.03)


def test_an_unstable_robot_is_marked_diverged_and_the_others_are_untouched():
    soft = random_robots(3, (3, 3, 2), seed=6, fill=0.9)
    hard = torch.where(soft[1].material > 0, 3, 0)
    batch = ts.Robots.cat([soft[0], ts.Robots(material=hard, phase=soft[1].phase,
                                              frequency=soft[1].frequency), soft[2]])
    base = ts.SimConfig(model="beam", cycles=1.0, settle_time=0.05, check_every=64)
    cfg = base.replace(dt=float(ts.simulate(soft[0], base.replace(cycles=0.0)).dt[0]))
    res = ts.simulate(batch, cfg)
    assert res.diverged.tolist() == [False, True, False]
    assert res.fitness[1] == -torch.inf and torch.isfinite(res.fitness[[0, 2]]).all()
    alone = ts.simulate(ts.Robots.cat([soft[0], soft[2]]), cfg)
    assert torch.equal(res.fitness[[0, 2]], alone.fitness)


def test_contain_flags_a_non_finite_entry_in_any_state_tensor_and_resets_only_those():
    bots = random_robots(5, (3, 3, 2), seed=3, fill=0.9)
    model = BeamModel.build(bots, ts.SimConfig(model="beam"))
    state = model.advance(model.rest_state(), torch.zeros(5, dtype=torch.bool), 0, 20)
    x, v, q, w = (t.clone() for t in (state.x, state.v, state.q, state.w))
    v[1, 0, 1, 0, 1] = torch.inf  # one entry per robot: robots 1, 2, 4 (not 0 or 3)
    q[2, 1, 0, 1, 2] = torch.nan
    w[0, 0, 0, 0, 4] = -torch.inf
    bad = dataclasses.replace(state, v=v, q=q, w=w)
    out, diverged = model.contain(bad, torch.zeros(5, dtype=torch.bool))
    assert diverged.tolist() == [False, True, True, False, True]
    rest = model.rest_state()
    assert torch.equal(out.x[..., [1, 2, 4]], rest.x[..., [1, 2, 4]])
    assert torch.equal(out.x[..., [0, 3]], x[..., [0, 3]])
    assert torch.isfinite(out.v).all() and torch.isfinite(out.q).all()


def test_clamped_voxels_stay_put_and_hard_robots_get_a_shorter_step():
    material = block(3, 1, 2)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[0] = True
    cfg = ts.SimConfig(model="beam", settle_time=0.02, cycles=0.2, dtype="float64")
    res = ts.simulate(robots(torch.stack([material, 3 * material]), frequency=10.0,
                             fixed=torch.stack([fixed, fixed])), cfg)
    rest = torch.tensor([[0.5 * L, 0.5 * L, 0.5 * L], [0.5 * L, 0.5 * L, 1.5 * L]],
                        dtype=torch.float64)
    assert torch.equal(res.voxel_centers[0, 0, 0], rest)
    assert float(res.dt[0] / res.dt[1]) == pytest.approx(math.sqrt(100 * 2 / 2), rel=1e-6)


def test_float32_follows_float64():
    bots = random_robots(2, (3, 3, 2), seed=4, fill=0.9)
    cfg = ts.SimConfig(model="beam", settle_time=0.05, cycles=1.0)
    f32 = ts.simulate(bots, cfg)
    f64 = ts.simulate(bots, cfg.replace(dtype="float64"))
    assert f32.fitness.dtype == torch.float32 and f64.fitness.dtype == torch.float64
    # Contact switches (stick/slip) amplify rounding, so agreement is to 1% of a voxel.
    torch.testing.assert_close(f32.voxel_centers.double(), f64.voxel_centers, rtol=0,
                               atol=1e-2 * L, equal_nan=True)


def test_beam_backends_are_checked():
    assert ts.SimConfig(model="beam", backend="auto").backend == "auto"
    assert ts.SimConfig(model="beam", backend="native").backend == "native"
    with pytest.raises(ValueError, match="^backend: 'triton' .* for model='beam'.*'lattice'"):
        ts.SimConfig(model="beam", backend="triton")
    with pytest.raises(ValueError, match="^model:"):
        ts.SimConfig(model="springs")
    with pytest.raises(ValueError, match="^poisson_ratio:"):
        ts.SimConfig(poisson_ratio=0.5)
    with pytest.raises(ValueError, match="^self_collision:"):
        ts.SimConfig(self_collision=1)


def test_traces_hold_voxel_poses_for_the_beam_and_corner_nodes_for_the_lattice():
    bots = random_robots(2, (3, 2, 2), seed=1, fill=0.9)
    cfg = ts.SimConfig(settle_time=0.01, cycles=0.2)
    beam = ts.simulate(bots, cfg, record_every=50).trace
    F = beam.time.shape[0]
    assert beam.model == "beam" and beam.nodes is None
    assert beam.positions.shape == (F, 2, 3, 2, 2, 3)
    assert beam.orientations.shape == (F, 2, 3, 2, 2, 4)
    norm = beam.orientations.norm(dim=-1)[:, bots.present]
    assert torch.allclose(norm, torch.ones_like(norm), atol=1e-5)
    lattice = ts.simulate(bots, cfg.replace(model="lattice"), record_every=50).trace
    assert lattice.model == "lattice" and lattice.orientations is None
    assert lattice.nodes.shape[2:] == (4, 3, 3, 3)
    assert lattice.voxel_centers().shape[1:] == beam.voxel_centers().shape[1:]
