"""Conservation laws and invariances: momentum, energy, translation, batch, determinism."""

from __future__ import annotations

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import L, block, random_robots, robots, vacuum
from torchsoft.physics.lattice.energy import energy
from torchsoft.physics.lattice.lattice import build_lattice
from torchsoft.physics.lattice.step import make_step


@pytest.mark.parametrize("backend", ["eager", "native"])
def test_actuated_robot_in_vacuum_does_not_self_propel(backend):
    bots = random_robots(3, (4, 4, 4), seed=3)
    cfg = ts.SimConfig(model="lattice",
                       floor=False, gravity=(0.0, 0.0, 0.0), dtype="float64", backend=backend,
                       settle_time=0.05, cycles=4.0)
    res = ts.simulate(bots, cfg, record_every=25)
    assert not res.diverged.any()
    # The body really moves: voxels swing by a good fraction of a voxel ...
    centers = res.trace.voxel_centers()
    swing = (centers - centers[:1]).abs().nan_to_num().amax()
    assert swing > 0.05 * L
    # ... but its centre of mass does not.
    assert float(res.displacement.abs().max()) < 1e-9


@pytest.mark.parametrize("floor, dt_fraction, drift_tol, swing_tol",
                         [(True, 0.3, 0.003, 0.02), (False, 0.9, 0.01, None)])
def test_energy_is_conserved_without_damping(floor, dt_fraction, drift_tol, swing_tol):
    bots = random_robots(2, (3, 3, 3), seed=5, fill=0.9)
    cfg = vacuum(model="lattice", gravity=(0.0, 0.0, -9.81 if floor else 0.0), floor=floor,
                 static_friction=0.0, kinetic_friction=0.0, dt_fraction=dt_fraction)
    lat = build_lattice(bots, cfg)
    step = make_step(lat.grid, cfg)
    g = torch.Generator().manual_seed(0)
    x = lat.rest_x.clone()
    x[2] += 0.2 * L  # drop from a fifth of a voxel, with random velocities
    v = 0.05 * torch.randn(x.shape, generator=g, dtype=x.dtype) * lat.movable
    zero = torch.zeros(lat.batch_size, dtype=x.dtype)
    e0 = energy(lat, x, v, cfg)
    series = []
    for _ in range(3000):
        x, v = step(lat, x, v, zero, zero, zero, lat.dt)
        series.append(energy(lat, x, v, cfg))
    e = torch.stack(series)  # [steps, B]
    # Symplectic Euler: energy oscillates about a constant; its running mean does not drift.
    drift = (e[-500:].mean(0) - e[:500].mean(0)).abs() / e0
    assert float(drift.max()) < drift_tol
    if swing_tol is not None:
        assert float(((e - e0).abs().amax(0) / e0).max()) < swing_tol


def test_energy_decays_with_damping():
    bots = random_robots(1, (3, 3, 3), seed=5, fill=0.9)
    cfg = ts.SimConfig(model="lattice",
                       floor=False, gravity=(0.0, 0.0, 0.0), dtype="float64", backend="eager")
    lat = build_lattice(bots, cfg)
    step = make_step(lat.grid, cfg)
    v = 0.05 * torch.randn(lat.rest_x.shape, generator=torch.Generator().manual_seed(1),
                           dtype=torch.float64) * lat.movable
    x, zero = lat.rest_x.clone(), torch.zeros(1, dtype=torch.float64)
    e = [float(energy(lat, x, v, cfg)[0])]
    for _ in range(4):
        for _ in range(200):
            x, v = step(lat, x, v, zero, zero, zero, lat.dt)
        e.append(float(energy(lat, x, v, cfg)[0]))
    assert all(b < a for a, b in zip(e, e[1:], strict=False))


def test_fitness_is_invariant_to_where_the_body_sits_in_its_grid():
    bots = random_robots(2, (4, 4, 4), seed=11)
    cfg = ts.SimConfig(model="lattice", dtype="float64", cycles=3.0, settle_time=0.2)
    base = ts.simulate(bots, cfg)
    shifted_material = torch.zeros(2, 7, 6, 5, dtype=torch.long)
    shifted_material[:, 2:6, 1:5, 1:5] = bots.material
    shifted_phase = torch.zeros(2, 7, 6, 5, dtype=torch.float64)
    shifted_phase[:, 2:6, 1:5, 1:5] = bots.phase
    moved = ts.simulate(ts.Robots(material=shifted_material, phase=shifted_phase,
                                  frequency=bots.frequency), cfg)
    torch.testing.assert_close(moved.fitness, base.fitness, rtol=1e-6, atol=1e-9)
    torch.testing.assert_close(moved.displacement, base.displacement, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("backend", ["eager", "native"])
def test_a_robot_alone_equals_the_same_robot_in_a_batch(backend):
    crowd = random_robots(40, (4, 4, 4), seed=2)
    cfg = ts.SimConfig(model="lattice", cycles=2.0, settle_time=0.1, backend=backend)
    together = ts.simulate(crowd, cfg)
    for i in (0, 17, 39):
        alone = ts.simulate(crowd[i], cfg)
        if backend == "native":
            # The kernel runs the same arithmetic per robot, whatever its neighbours.
            assert torch.equal(alone.fitness, together.fitness[i:i + 1])
            assert torch.equal(alone.voxel_centers.nan_to_num(),
                               together.voxel_centers[i:i + 1].nan_to_num())
        else:
            # Eager tensor ops may vectorise a lone robot differently: float tolerance.
            torch.testing.assert_close(alone.fitness, together.fitness[i:i + 1],
                                       rtol=1e-4, atol=1e-5)


def test_native_kernel_equals_the_eager_reference():
    bots = random_robots(6, (5, 4, 3), seed=8)
    for dtype, tol in (("float64", 1e-10), ("float32", 2e-4)):
        cfg = ts.SimConfig(model="lattice", cycles=2.0, settle_time=0.1, dtype=dtype)
        eager = ts.simulate(bots, cfg.replace(backend="eager"), record_every=50)
        fast = ts.simulate(bots, cfg.replace(backend="native"), record_every=50)
        torch.testing.assert_close(fast.fitness, eager.fitness, rtol=tol, atol=tol)
        torch.testing.assert_close(fast.trace.nodes, eager.trace.nodes, rtol=tol, atol=tol * L)


def test_native_kernel_equals_the_eager_reference_on_a_slope_with_hard_voxels():
    material = block(3, 3, 2)
    material[1, 1, 1] = 3
    material[0, :, 1] = 2
    bots = robots(material, frequency=6.0)
    cfg = ts.SimConfig(model="lattice",
                       dtype="float64", cycles=2.0, settle_time=0.1, gravity=(7.0, 2.0, -6.5))
    eager = ts.simulate(bots, cfg.replace(backend="eager"))
    fast = ts.simulate(bots, cfg.replace(backend="native"))
    torch.testing.assert_close(fast.voxel_centers, eager.voxel_centers, rtol=1e-9, atol=1e-12)
    assert float(eager.fitness[0]) > 0.1  # it really slid


@pytest.mark.parametrize("backend", ["eager", "native"])
def test_simulation_is_deterministic(backend):
    bots = random_robots(5, (4, 4, 4), seed=4)
    cfg = ts.SimConfig(model="lattice", cycles=2.0, settle_time=0.1, backend=backend)
    a, b = ts.simulate(bots, cfg), ts.simulate(bots, cfg)
    assert torch.equal(a.fitness, b.fitness)
    assert torch.equal(a.voxel_centers.nan_to_num(), b.voxel_centers.nan_to_num())


def test_each_robot_runs_for_its_own_frequency():
    bots = random_robots(2, (3, 3, 3), seed=1)
    bots = ts.Robots(material=bots.material, phase=bots.phase,
                     frequency=torch.tensor([5.0, 10.0], dtype=torch.float64))
    cfg = ts.SimConfig(model="lattice", cycles=4.0, settle_time=0.1)
    res = ts.simulate(bots, cfg)
    duration = res.steps.double() * res.dt.double()
    torch.testing.assert_close(duration, torch.tensor([0.1 + 4 / 5, 0.1 + 4 / 10],
                                                      dtype=torch.float64),
                               atol=float(res.dt.max()), rtol=0)
    alone = ts.simulate(bots[1], cfg)
    assert torch.equal(alone.fitness, res.fitness[1:])
