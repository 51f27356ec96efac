"""The beam kernel on the ground (physics/world.py; beam/ground.h, tile_voxels.inc) against
the eager path's translate_ground, and the mechanics of a block on a slope and a step
through the kernel."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import L, random_robots
from torchsoft.physics.beam import native
from torchsoft.physics.beam.model import BeamModel
from torchsoft.physics.beam.step import BeamState

pytestmark = pytest.mark.skipif(not native.available(), reason="needs a C++ compiler")

WORLDS = {
    "flat": {"kind": "flat"},
    "slope": {"kind": "slope", "angle": 20.0},
    "steps": {"kind": "steps", "rise": 0.5, "run": 2.0, "start": 0.0},
    "rough": {"kind": "rough", "height": 0.5, "wavelength": 1.5, "seed": 3},
}
RULES = ("vx1", "vx2", "stick_slip")
FIELDS = ("x", "v", "q", "w", "static")


def single_voxels(count: int = 12) -> ts.Robots:
    """One voxel a robot, each in another cell of a 4x3x2 grid (so at another x, y on the
    ground), muscle or passive: no links, so that the kernel's and the eager path's states
    differ only by what the ground and the friction compute."""
    material = torch.zeros((count, 4, 3, 2), dtype=torch.long)
    for b in range(count):
        material[b, b % 4, (b // 4) % 3, b % 2] = 2 if b % 3 else 1
    g = torch.Generator().manual_seed(0)
    return ts.Robots(material=material,
                     phase=torch.rand(material.shape, generator=g, dtype=torch.float64),
                     frequency=5 + 5 * torch.rand(count, generator=g, dtype=torch.float64))


def copy(state: BeamState) -> BeamState:
    """The state with every tensor copied (the kernel advances its tensors in place)."""
    history = type(state.history)(**{f.name: getattr(state.history, f.name).clone()
                                     for f in dataclasses.fields(state.history)})
    return BeamState(x=state.x.clone(), v=state.v.clone(), q=state.q.clone(),
                     w=state.w.clone(), static=state.static.clone(), history=history)


def exact_sqrt(x: torch.Tensor) -> torch.Tensor:
    """The correctly rounded square root (numpy's), as the kernel's std::sqrt."""
    return torch.from_numpy(np.sqrt(x.contiguous().numpy()))


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("world", list(WORLDS))
def test_native_equals_eager_bit_for_bit_for_single_voxels(monkeypatch, world, rule, dtype):
    # torch.sqrt is not correctly rounded on every CPU (about 20% of float32 and 1% of
    # float64 results an ulp off on AMD EPYC with torch 2.13); world.py's exact.sqrt fixes
    # float32 but keeps torch's float64; with the correctly rounded one (the kernel's)
    # the states agree bit for bit over the whole run:
    # sliding, sticking, bumps and risers (sideways gravity pushes the voxels against the
    # first riser, at their front faces)
    monkeypatch.setattr(torch, "sqrt", exact_sqrt)
    bots = single_voxels()
    cfg = ts.SimConfig(model="beam", dtype=dtype, world=WORLDS[world], friction=rule,
                       settle_time=0.05, cycles=1.0, gravity=(2.0, 1.0, -9.81))
    models = {b: BeamModel.build(bots, cfg.replace(backend=b)) for b in ("eager", "native")}
    states = {b: m.rest_state() for b, m in models.items()}
    frozen = torch.zeros(bots.batch_size, dtype=torch.bool)
    end = int(models["eager"].end_steps.min())  # (past a robot's end its flag is not kept)
    k = 0
    for n in (1, 50, 100, end - 151):
        for b in states:
            states[b] = models[b].advance(states[b], frozen, k, n)
        k += n
        for f in FIELDS:
            assert torch.equal(getattr(states["eager"], f), getattr(states["native"], f)), (k, f)
    moved = (states["eager"].x - models["eager"].body.rest_x).abs().max()
    assert float(moved) > 0.05 * L  # the comparison saw motion
    assert bool(states["eager"].static.any())  # and sticking


TOLERANCE = {"float64": 1e-12, "float32": 1e-5}  # of L in x, of the largest |v| in v


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("world", list(WORLDS))
def test_native_step_equals_eager_step_along_a_random_robots_run(world, rule, dtype):
    # Random robots: the link forces of the two paths differ by rounding (as on the flat
    # floor), and contact switches amplify it over a run (on a slope the tangential velocity
    # of a held voxel is recomputed, and its exact-zero tests decide on rounding), so the
    # kernel's step is checked from the eager path's states along its run, every 25 steps.
    bots = random_robots(5, (3, 3, 3), seed=11, fill=0.8)
    cfg = ts.SimConfig(model="beam", dtype=dtype, world=WORLDS[world], friction=rule,
                       settle_time=0.05, cycles=1.0)
    eager = BeamModel.build(bots, cfg.replace(backend="eager"))
    frozen = torch.zeros(bots.batch_size, dtype=torch.bool)
    state, k = eager.rest_state(), 0
    tol = TOLERANCE[dtype]
    for check in range(0, int(eager.end_steps.min()) - 1, 25):
        state, k = eager.advance(state, frozen, k, check - k), check
        fused = BeamModel.build(bots, cfg.replace(backend="native"))
        a = eager.advance(copy(state), frozen, k, 1)
        b = fused.advance(copy(state), frozen, k, 1)
        assert torch.equal(a.static, b.static), k
        assert float((a.x - b.x).abs().max()) <= tol * L, k
        assert float((a.v - b.v).abs().max()) <= tol * float(a.v.abs().max()), k
    moved = (state.x - eager.body.rest_x).abs().max()
    assert float(moved) > 1e-3 * L


def block_on(world: dict, **changes) -> ts.SimResult:
    """One muscle voxel at rest on the ground, unactuated and undamped (float64, native)."""
    bots = ts.Robots(material=torch.full((1, 1, 1, 1), 2, dtype=torch.long),
                     phase=torch.zeros(1, 1, 1, 1), frequency=torch.tensor([2.0]))
    cfg = ts.SimConfig(model="beam", backend="native", world=world, friction="stick_slip",
                       amplitude=0.0, global_damping=0.0, dtype="float64", settle_time=0.3,
                       cycles=2.0, **changes)
    return ts.simulate(bots, cfg, record_every=50)


def along_slope(result: ts.SimResult, angle: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The block's time [F] and its travel up the slope from its start [F], metres."""
    c = result.trace.voxel_centers()[:, 0].nanmean(dim=(1, 2, 3)).double()  # [F, 3]
    a = math.radians(angle)
    up = torch.tensor([math.cos(a), 0.0, math.sin(a)], dtype=torch.float64)
    return result.trace.time[:, 0].double(), (c - c[0]) @ up


def test_a_block_on_a_30_degree_slope_sticks():
    # tan 30 = 0.58 < mu_s = 1: static friction holds it
    t, s = along_slope(block_on({"kind": "slope", "angle": 30.0}), 30.0)
    assert len(t) > 20
    assert float(s.abs().max()) < 1e-6 * L


def test_a_block_on_a_50_degree_slope_slides_with_coulombs_acceleration():
    # tan 50 = 1.19 > mu_s = 1: it slides, with a = g (sin 50 - mu_d cos 50)
    t, s = along_slope(block_on({"kind": "slope", "angle": 50.0}), 50.0)
    h = len(t) // 2
    ts_ = t[h:]
    basis = torch.stack([torch.ones_like(ts_), ts_, 0.5 * ts_ * ts_], 1)
    fit = torch.linalg.lstsq(basis, s[h:, None]).solution[:, 0]
    a = math.radians(50.0)
    expected = 9.81 * (math.sin(a) - 0.5 * math.cos(a))
    assert -float(fit[2]) == pytest.approx(expected, rel=0.01)


def test_a_block_dropped_onto_a_tread_comes_to_rest_on_it():
    world = {"kind": "steps", "rise": 1.0, "run": 4.0, "start": 1.0}
    bots = ts.Robots(material=torch.full((1, 1, 1, 1), 2, dtype=torch.long),
                     phase=torch.zeros(1, 1, 1, 1), frequency=torch.tensor([2.0]))
    cfg = ts.SimConfig(model="beam", backend="native", world=world, friction="stick_slip",
                       amplitude=0.0, global_damping=0.0, dtype="float64", settle_time=0.3,
                       cycles=1.0)
    model = BeamModel.build(bots, cfg)
    state = model.rest_state()
    # from its place on the floor (front face at x = 0) to 2 L above the first tread's middle
    tread = world["rise"] * L
    state.x[0] += (world["start"] + 0.5 * world["run"]) * L + 0.5 * L
    state.x[2] += tread + 2.0 * L
    state = model.advance(state, torch.zeros(1, dtype=torch.bool), 0,
                          int(model.end_steps[0]))
    centre = model.center_of_mass(state)[:, 0]
    assert float(centre[2]) == pytest.approx(tread + 0.5 * L, abs=0.01 * L)
    assert abs(float(centre[0]) - (world["start"] + 0.5 * world["run"]) * L) < 0.5 * L


@pytest.mark.parametrize("rule", ["stick_slip", "vx2"])
@pytest.mark.parametrize("backend", ["eager", "native"])
def test_a_held_block_that_breaks_free_does_not_slide_across_the_slope(backend, rule):
    """A voxel held by static friction on a 50 degree slope (beyond mu_s = 1), whose
    tangential velocity is rounding noise across the slope (the projection of a held
    voxel's velocity onto a tilted plane leaves such noise): it breaks free, and its first
    step moves in the slope's plane of fall, not across it. Taken at face value, the noise
    would point stick_slip's kinetic friction of that step (mu_d N, a velocity change of
    mu_d g cos 50 dt) across the slope, and vx2 would carry the noise on."""
    bots = ts.Robots(material=torch.full((1, 1, 1, 1), 2, dtype=torch.long),
                     phase=torch.zeros(1, 1, 1, 1), frequency=torch.tensor([2.0]))
    cfg = ts.SimConfig(model="beam", backend=backend, world={"kind": "slope", "angle": 50.0},
                       friction=rule, amplitude=0.0, global_damping=0.0, dtype="float64")
    model = BeamModel.build(bots, cfg)
    state = model.rest_state()
    present = model.body.present
    state.v[1] = torch.where(present, 1e-12, 0.0)  # across the slope (it falls along x)
    state = dataclasses.replace(state, static=present.clone())
    state = model.advance(state, torch.zeros(1, dtype=torch.bool), 0, 1)
    assert not bool(state.static[present])  # it broke free
    assert float(state.v[0][present].abs()) > 0.0  # and moves in the slope's plane (x, z)
    assert float(state.v[1][present].abs()) == 0.0  # not across it
