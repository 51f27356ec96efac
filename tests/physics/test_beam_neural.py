"""The closed-loop controller (controller 'neural') inside the beam model: the network
against plain-Python formulas, its sensors, its timing and its batch invariance."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import torchsoft as ts
from tests.control.test_neural import reference as reference_network
from tests.physics.helpers import L, random_robots
from torchsoft.control.neural import FREQUENCY, UPDATES_PER_CYCLE
from torchsoft.physics.beam import native
from torchsoft.physics.beam import neural as beam_neural
from torchsoft.physics.beam.model import BeamModel

EAGER = dict(backend="eager", dtype="float64")


def neural_robots(material, synapses, frequency=FREQUENCY) -> ts.Robots:
    """Robots [B, X, Y, Z] with synapses [B, X, Y, Z, 16] (or one [16] for every voxel)."""
    material = torch.as_tensor(material, dtype=torch.long)
    if material.dim() == 3:
        material = material[None]
    w = torch.as_tensor(synapses, dtype=torch.float32)
    if w.dim() == 1:
        w = w.expand(*material.shape, 16).clone()
    B = material.shape[0]
    return ts.Robots(material=material, phase=torch.zeros(material.shape, dtype=torch.float64),
                     frequency=torch.full((B,), float(frequency), dtype=torch.float64),
                     synapses=w)


def random_neural(n: int, grid=(3, 3, 3), seed: int = 0, fill: float = 0.8) -> ts.Robots:
    bots = random_robots(n, grid, seed=seed, fill=fill)
    g = torch.Generator().manual_seed(seed + 1000)
    w = torch.randint(-1, 2, (*bots.material.shape, 16), generator=g).float()
    return dataclasses.replace(bots, frequency=torch.full((n,), FREQUENCY, dtype=torch.float64),
                               synapses=w)


def weights(**entries: float) -> list[float]:
    """A synapse vector with the given entries (w0=..., w14=...) and zeros elsewhere."""
    w = [0.0] * 16
    for name, value in entries.items():
        w[int(name[1:])] = value
    return w


def update_steps(dt: float, steps: int, frequency: float = FREQUENCY) -> list[int]:
    """The steps at whose start the network updates: t - t_last >= T / 5, t_last = -999."""
    interval = (1.0 / frequency) / UPDATES_PER_CYCLE
    out, last = [], -999.0
    for k in range(steps):
        t = k * dt
        if t - last >= interval:
            out.append(k)
            last = t
    return out


def test_one_voxels_network_follows_the_formulas_step_by_step():
    # a 3-voxel bar; every voxel's network reads all four inputs and its own recurrences
    w = [1, -1, 1, 1, -1, 1, 1, -1, 1, -1, 1, 1, -1, 1, 1, -1]
    material = torch.tensor([[[2]], [[1]], [[2]]])
    bots = neural_robots(material, w)
    cfg = ts.SimConfig(settle_time=0.0, cycles=0.6, **EAGER)
    res = ts.simulate(bots, cfg, record_every=1)
    dt = float(res.dt[0])
    steps = int(res.steps[0])
    ups = update_steps(dt, steps)
    assert len(ups) >= 3 and ups[0] == 0
    outputs, touch = res.trace.outputs[:, 0, :, 0, 0], res.trace.touch[:, 0, :, 0, 0]  # [F, 3]
    state = [(0.0, 0.0, 0.0)] * 3  # (h1, h2, out) per voxel
    for k in ups:
        t = k * dt
        cpg = math.sin(2 * math.pi * math.modf(FREQUENCY * t)[0])
        outs = [s[2] for s in state]
        local = [outs[1], (outs[0] + outs[2]) / 2, outs[1]]
        state = [reference_network(w, cpg, float(touch[k + 1, i]), local[i], *state[i])
                 for i in range(3)]
        for i in range(3):
            assert float(outputs[k + 1, i]) == pytest.approx(state[i][2], abs=1e-14)
            assert float(outputs[k, i]) != float(outputs[k + 1, i]) or k == 0
    # between updates the outputs hold
    held = [k for k in range(1, steps) if k not in ups]
    assert torch.equal(outputs[[k + 1 for k in held]], outputs[held])


def test_touch_toggles_when_a_voxel_is_lifted_and_lowered():
    bots = neural_robots(torch.ones(2, 1, 1, dtype=torch.long), weights(w2=1.0, w14=1.0))
    cfg = ts.SimConfig(settle_time=0.0, cycles=1.0, self_collision=False, **EAGER)
    model = BeamModel.build(bots, cfg)
    dt = float(model.dt[0])
    ups = update_steps(dt, 400)
    frozen = torch.zeros(1, dtype=torch.bool)
    state = model.advance(model.rest_state(), frozen, 0, 1)  # update at t = 0: on the floor
    assert state.neural.touch[:2, 0, 0, 0].tolist() == [1.0, 1.0]
    readings = []
    for lift in (2 * L, 0.0, 3 * L):
        x = state.x.clone()
        x[2] += lift
        state = dataclasses.replace(state, x=x)
        k0 = ups[len(readings) + 1]
        state = model.advance(state, frozen, k0, 1)  # one update step, at k0
        readings.append(state.neural.touch[:2, 0, 0, 0].tolist())
        x = state.x.clone()
        x[2] -= lift
        state = dataclasses.replace(state, x=x)
    assert readings == [[-1.0, -1.0], [1.0, 1.0], [-1.0, -1.0]]


def test_touch_is_the_floor_envelope_at_the_voxels_size():
    bots = neural_robots(torch.ones(1, 1, 1, dtype=torch.long), weights(w14=1.0))
    model = BeamModel.build(bots, ts.SimConfig(**EAGER))
    x = model.body.rest_x.clone()
    size = torch.ones_like(model.body.actuation)
    for z, grown, expect in ((0.5 * L - 1e-6, 1.0, 1.0), (0.5 * L + 1e-6, 1.0, -1.0),
                             (0.5 * L + 1e-6, 1.01, 1.0)):
        x[2, 0, 0, 0, 0] = z
        s = size * grown
        touch = beam_neural.touch_sensor(model.body, x, s, L)
        assert float(touch[0, 0, 0, 0]) == expect
    assert float(touch[1, 0, 0, 0]) == 0.0  # an empty (padding) cell has no sensor


def test_a_cpg_only_network_is_open_loop_tanh_tanh_sin():
    w = weights(w1=1.0, w14=1.0)  # CPG -> h1 -> out, nothing else
    material = torch.zeros(2, 3, 2, 2, dtype=torch.long)
    material[0] = 2
    material[1, :, 0, 0] = 1
    material[1, 0, 0, 0] = 2
    bots = neural_robots(material, w)
    cfg = ts.SimConfig(settle_time=0.0, cycles=1.0, **EAGER)
    res = ts.simulate(bots, cfg, record_every=1)
    for b in range(2):
        dt, steps = float(res.dt[b]), int(res.steps[b])
        present = bots.material[b] > 0
        for k in update_steps(dt, steps):
            cpg = math.sin(2 * math.pi * math.modf(FREQUENCY * k * dt)[0])
            out = res.trace.outputs[k + 1, b][present]
            assert torch.allclose(out, torch.full_like(out, math.tanh(math.tanh(cpg))),
                                  rtol=0, atol=1e-15)
    # the network's output drives the muscles' size: the body moves
    moved = (res.voxel_centers[0] - res.trace.positions[0, 0]).abs().nan_to_num().max()
    assert float(moved) > 1e-4 * L


def test_the_local_input_averages_over_bonded_neighbours_only():
    # An L of three voxels, A (driven by its bias) with neighbours B and C bonded to it;
    # D touches A only along an edge (not bonded); E is bonded to B. B, C, D, E read the
    # local input only, so after the second update each holds tanh(tanh(mean)).
    material = torch.zeros(3, 3, 1, dtype=torch.long)
    a, b, c, d, e = (1, 1), (0, 1), (1, 0), (2, 2), (0, 2)
    for cell in (a, b, c, d, e):
        material[cell[0], cell[1], 0] = 1
    w = torch.zeros(3, 3, 1, 16)
    w[..., 3] = 1.0  # local -> h1
    w[..., 14] = 1.0
    w[a[0], a[1], 0] = torch.tensor(weights(w0=1.0, w14=1.0))
    bots = neural_robots(material, w[None])
    cfg = ts.SimConfig(settle_time=0.0, cycles=0.5, floor=False, gravity=(0.0, 0.0, 0.0),
                       self_collision=False, **EAGER)
    res = ts.simulate(bots, cfg, record_every=1)
    ups = update_steps(float(res.dt[0]), int(res.steps[0]))
    out = res.trace.outputs[:, 0, :, :, 0]
    first, second = out[ups[0] + 1], out[ups[1] + 1]
    oa = math.tanh(math.tanh(1.0))
    assert float(first[a]) == pytest.approx(oa, abs=1e-15)
    assert all(float(first[cell]) == 0.0 for cell in (b, c, d, e))
    f = lambda mean: math.tanh(math.tanh(mean))  # noqa: E731
    assert float(second[b]) == pytest.approx(f(oa / 2), abs=1e-15)  # A and E (0)
    assert float(second[c]) == pytest.approx(f(oa), abs=1e-15)  # A alone
    assert float(second[d]) == 0.0  # no bonds: reads 0
    assert float(second[e]) == 0.0  # B's previous output was 0


def test_a_neural_robot_is_bit_identical_alone_and_in_a_batch():
    crowd = random_neural(5, seed=21)
    cfg = ts.SimConfig(settle_time=0.02, cycles=0.6, backend="eager")
    together = ts.simulate(crowd, cfg)
    for b in (0, 3):
        alone = ts.simulate(crowd[b], cfg)
        assert torch.equal(alone.fitness, together.fitness[b:b + 1])
        assert torch.equal(alone.voxel_centers.nan_to_num(),
                           together.voxel_centers[b:b + 1].nan_to_num())


def test_a_neural_robot_file_replays_exactly_and_an_old_file_loads_as_phase(tmp_path):
    bots = random_neural(2, seed=22)
    cfg = ts.SimConfig(settle_time=0.02, cycles=0.6, backend="eager")
    first = ts.simulate(bots, cfg)
    path = ts.save_robots(tmp_path / "neural.npz", bots)
    again = ts.load_robots(path)
    assert again.controller == "neural" and torch.equal(again.synapses, bots.synapses)
    assert torch.equal(ts.simulate(again, cfg).fitness, first.fitness)
    phase = dataclasses.replace(bots, synapses=None)
    loaded = ts.load_robots(ts.save_robots(tmp_path / "phase.npz", phase))
    assert loaded.controller == "phase" and loaded.synapses is None
    # the synapses change the result: the file is not replayed as a phase robot
    assert not torch.equal(ts.simulate(loaded, cfg).fitness, first.fitness)


def test_passive_voxels_compute_outputs_but_do_not_actuate():
    w = weights(w0=1.0, w14=1.0)  # out = tanh(tanh(1)) from the first update
    bots = neural_robots(torch.ones(2, 2, 2, dtype=torch.long), w)
    cfg = ts.SimConfig(settle_time=0.0, cycles=0.5, **EAGER)
    res = ts.simulate(bots, cfg, record_every=10)
    assert float(res.trace.outputs[-1].min()) > 0.6  # every passive voxel has an output
    silent = ts.simulate(neural_robots(torch.ones(2, 2, 2, dtype=torch.long), [0.0] * 16),
                         cfg, record_every=10)
    assert float(silent.trace.outputs.abs().max()) == 0.0
    # and none of them grew: the body moves as one whose networks are silent
    assert torch.equal(res.trace.positions, silent.trace.positions)
    muscle = ts.simulate(neural_robots(torch.full((2, 2, 2), 2), w), cfg, record_every=10)
    assert not torch.equal(muscle.trace.positions, silent.trace.positions)


@pytest.mark.skipif(not native.available(), reason="needs a C++ compiler")
@pytest.mark.parametrize("world", ["floor", "no-collision", "vacuum"])
def test_native_equals_eager_for_neural_robots(world):
    changes = {"floor": {}, "no-collision": {"self_collision": False},
               "vacuum": {"floor": False, "gravity": (0.0, 0.0, 0.0)}}[world]
    bots = random_neural(4, seed=23)
    # float32: the same operations, bit for bit through the run (10 network updates)
    cfg = ts.SimConfig(settle_time=0.02, cycles=2.0, **changes)
    eager = ts.simulate(bots, cfg.replace(backend="eager"), record_every=25)
    fused = ts.simulate(bots, cfg.replace(backend="native"), record_every=25)
    for field in ("outputs", "touch", "positions", "orientations"):
        assert torch.equal(getattr(fused.trace, field), getattr(eager.trace, field)), field
    assert torch.equal(fused.fitness, eager.fitness)
    assert float(eager.trace.outputs.abs().max()) > 0.1
    assert bool((eager.trace.touch == 1).any()) == (world != "vacuum")
    # float64: the physics agrees to rounding (test_beam_native), the networks exactly
    cfg = cfg.replace(dtype="float64")
    eager = ts.simulate(bots, cfg.replace(backend="eager"), record_every=25)
    fused = ts.simulate(bots, cfg.replace(backend="native"), record_every=25)
    torch.testing.assert_close(fused.trace.positions, eager.trace.positions, rtol=0,
                               atol=1e-12 * L)
    torch.testing.assert_close(fused.trace.outputs, eager.trace.outputs, rtol=0, atol=1e-12)
    assert torch.equal(fused.trace.touch, eager.trace.touch)


@pytest.mark.skipif(not native.available(), reason="needs a C++ compiler")
def test_native_neural_robot_is_bit_identical_alone_and_in_a_large_batch():
    crowd = random_neural(40, seed=24)  # more than one tile
    cfg = ts.SimConfig(settle_time=0.02, cycles=0.4, backend="native")
    together = ts.simulate(crowd, cfg)
    for b in (0, 37):
        alone = ts.simulate(crowd[b], cfg)
        assert torch.equal(alone.fitness, together.fitness[b:b + 1])


def test_the_vx1_settle_stops_a_robot_whose_kinetic_energy_is_decreasing():
    bots = random_neural(2, seed=25)
    cfg = ts.SimConfig(settle_time=0.05, cycles=1.0, **EAGER)
    model = BeamModel.build(bots, cfg)
    half_m, half_i = beam_neural.voxel_halves(cfg.voxel_size, cfg.density)
    frozen = torch.zeros(2, dtype=torch.bool)
    state = model.rest_state()
    settle_steps = int(math.ceil(cfg.settle_time / float(model.dt[0])))
    stops = 0
    for k in range(settle_steps + 30):
        before = state.neural.energy.clone()
        state = model.advance(state, frozen, k, 1)
        settling = k * model.dt.double() < cfg.settle_time
        decreasing = (before[0] + before[1]) + before[2] < (before[3] + before[4]) + before[5]
        for b in range(2):
            still = bool((state.v[..., b] == 0).all() and (state.w[..., b] == 0).all())
            assert still == bool(settling[b] and decreasing[b]), (k, b)
            stops += still
        energy = beam_neural.kinetic_energy(state.v, state.w, half_m, half_i)
        expect = torch.where(settling, energy, before[0])
        assert torch.equal(state.neural.energy[0], expect)
    assert stops > 5
    # the Voxelyze library's preset has no such settle
    vx2 = BeamModel.build(bots, ts.SimConfig.voxelyze2().replace(settle_time=0.05, **EAGER))
    state = vx2.rest_state()
    state = vx2.advance(state, frozen, 0, 40)
    assert torch.equal(state.neural.energy, torch.full_like(state.neural.energy, -1.0))


def test_under_vx1_a_voxel_on_the_floor_does_not_slide():
    # the neural simulator's CalcFloorEffect: every voxel in contact is held in place
    bots = random_neural(2, seed=26)
    cfg = ts.SimConfig(settle_time=0.0, cycles=1.0, **EAGER)
    model = BeamModel.build(bots, cfg)
    frozen = torch.zeros(2, dtype=torch.bool)
    state = model.rest_state()
    held_seen = moved_seen = 0
    for k in range(120):
        size = beam_neural.neural_size(model.body, state.neural)
        held = (0.5 * L * size - state.x[2] > 0) & model.body.present
        before = state.x
        state = model.advance(state, frozen, k, 1)
        assert torch.equal(state.x[:2][:, held], before[:2][:, held])
        assert bool((state.v[:2][:, held] == 0).all())
        free = model.body.present & ~held
        held_seen += int(held.sum())
        moved_seen += int((state.x[:2][:, free] != before[:2][:, free]).any(0).sum())
    assert held_seen > 100 and moved_seen > 100
    # the Voxelyze library's preset applies mu_s and mu_d instead: contacts may slide
    vx2 = BeamModel.build(bots, ts.SimConfig.voxelyze2().replace(settle_time=0.0, **EAGER))
    state = vx2.rest_state()
    slid = False
    for k in range(120):
        size = beam_neural.neural_size(vx2.body, state.neural)
        held = (0.5 * L * size - state.x[2] > 0) & vx2.body.present
        before = state.x
        state = vx2.advance(state, frozen, k, 1)
        slid = slid or bool((state.x[:2][:, held] != before[:2][:, held]).any())
    assert slid
