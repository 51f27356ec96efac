"""Worlds and the stick-slip friction against mechanics (eager path; the native kernel's
agreement is tests/physics/test_native_ground.py), and the flat floor unchanged."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import random_robots
from torchsoft.physics import world as wd
from torchsoft.physics.world import World

G, L = 9.81, 0.01


def one_voxel() -> ts.Robots:
    return ts.Robots(material=torch.full((1, 1, 1, 1), 2), phase=torch.zeros(1, 1, 1, 1),
                     frequency=torch.tensor([2.0]))


def along_slope(angle: float, friction: str, backend: str = "eager"):
    """A voxel started at rest on a slope of ``angle`` degrees: (times [F], its travel up
    the slope [F], metres), without global damping (a drag on the velocity)."""
    cfg = ts.SimConfig(world={"kind": "slope", "angle": angle}, friction=friction,
                       backend=backend, amplitude=0.0, settle_time=0.3, cycles=2,
                       dtype="float64", global_damping=0.0)
    res = ts.simulate(one_voxel(), cfg, record_every=50)
    c = res.trace.voxel_centers()[:, 0, 0, 0, 0].double()  # [F, 3]
    a = math.radians(angle)
    up = torch.tensor([math.cos(a), 0.0, math.sin(a)], dtype=torch.float64)
    return res.trace.time[:, 0].double(), (c - c[0]) @ up


def acceleration(t: torch.Tensor, s: torch.Tensor) -> float:
    """a of s = s0 + v0 t + a t^2 / 2 fitted over the second half."""
    h = len(t) // 2
    T = t[h:]
    A = torch.stack([torch.ones_like(T), T, 0.5 * T * T], 1)
    return float(torch.linalg.lstsq(A, s[h:, None]).solution[2, 0])


def test_stick_slip_holds_a_block_at_30_degrees_and_slides_it_at_50_as_coulomb_says():
    """mu_s = 1, mu_d = 0.5: tan 30 < mu_s holds; tan 50 > mu_s slides with
    a = g (sin 50 - mu_d cos 50) down the slope."""
    t, s = along_slope(30.0, "stick_slip")
    assert s.abs().max() < 1e-6 * L
    t, s = along_slope(50.0, "stick_slip")
    expected = -G * (math.sin(math.radians(50)) - 0.5 * math.cos(math.radians(50)))
    assert acceleration(t, s) == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("friction", ["vx1", "vx2"])
def test_voxelyzes_friction_lets_a_block_slide_down_a_30_degree_slope(friction):
    """The reason for stick_slip: VX1 holds only at exactly zero tangential speed, which
    the projection onto a tilted plane never gives, and VX2 starts every contact sliding;
    both slide at 30 degrees with the kinetic acceleration, which Coulomb does not allow."""
    t, s = along_slope(30.0, friction)
    kinetic = -G * (math.sin(math.radians(30)) - 0.5 * math.cos(math.radians(30)))
    assert acceleration(t, s) == pytest.approx(kinetic, rel=1e-2)


def test_a_block_dropped_on_a_step_comes_to_rest_on_its_top():
    """A voxel dropped from 2 L above the second tread (rise 1 L) settles with its centre
    half a voxel above the tread, and it stays there."""
    world = World(kind="steps", rise=1.0, run=4.0, start=1.0)
    cfg = ts.SimConfig(world=world, friction="stick_slip", backend="eager", amplitude=0.0,
                       settle_time=0.6, cycles=1, dtype="float64")
    from torchsoft.physics.beam.model import BeamModel
    from torchsoft.physics.fitness import distance
    from torchsoft.physics.simulate import _run

    model = BeamModel.build(one_voxel(), cfg)
    state = model.rest_state()
    # placed at the front face x = 0; move it over the first riser (tread 1 at 1..5 L),
    # 2 L above the tread's top
    x = state.x.clone()
    x[0] += 3.0 * L
    x[2] += 3.0 * L
    import dataclasses
    state = dataclasses.replace(state, x=x)
    out = _run(model, cfg, 20, 90, distance, state=state)
    z = out["positions"][:, 2, 0, 0, 0, 0]  # [F]
    assert z[0] > 3.4 * L  # it started 2 L above the tread
    assert z[-1] == pytest.approx(1.0 * L + 0.5 * L, abs=0.01 * L)
    assert (z[-10:] - z[-1]).abs().max() < 0.01 * L


def test_a_voxel_starts_resting_on_each_ground():
    """placement: the lowest contact touches (depth ~0) and none is deep in the ground."""
    robots = random_robots(6, grid=(4, 4, 4), seed=3)
    for world in (World(kind="slope", angle=20.0), World(kind="rough", height=1.0, seed=5),
                  World(kind="steps", rise=0.5, run=2.0, start=0.0)):
        cfg = ts.SimConfig(world=world, backend="eager")
        from torchsoft.physics.beam.body import build_body

        body = build_body(robots, cfg)
        depth = wd.ground(world, body.rest_x, torch.full_like(body.rest_x[0], 0.5 * L), L)[0]
        depth = torch.where(body.present, depth, -math.inf).flatten(0, 2).amax(0)  # [B]
        assert (depth > 0).all() and (depth < 0.05 * L).all(), (world.kind, depth / L)


def reference_rough(world: World, x: float, y: float) -> float:
    """The rough ground's formula in plain Python: h = height u_ij b(t_x) b(t_y)."""
    w = world.wavelength * L
    i, j = math.floor(x / w), math.floor(y / w)
    tx, ty = x / w - i, y / w - j
    a, b, c, d = 374761393, 668265263, 2147483629, 1274126177
    n = (i * a + j * b + world.seed * c) & 0xFFFFFFFF
    n = ((n ^ (n >> 13)) * d) & 0xFFFFFFFF
    n ^= n >> 16
    u = 0.25 + 0.75 * (n & 0xFFFF) / 65536

    def bump(t):
        return 16 * t * t * (1 - t) * (1 - t)

    return world.height * L * u * bump(tx) * bump(ty)


def test_the_rough_grounds_height_field_matches_its_formula():
    world = World(kind="rough", height=0.7, wavelength=2.5, seed=11)
    gen = torch.Generator().manual_seed(0)
    x = (torch.rand(500, generator=gen, dtype=torch.float64) - 0.5) * 0.4
    y = (torch.rand(500, generator=gen, dtype=torch.float64) - 0.5) * 0.4
    h = wd.height(world, x, y, L)
    expected = torch.tensor([reference_rough(world, float(a), float(b))
                             for a, b in zip(x, y, strict=True)], dtype=torch.float64)
    torch.testing.assert_close(h, expected, rtol=1e-12, atol=1e-15)
    assert h.max() <= 0.7 * L and h.max() > 0.5 * L  # some bump nearly reaches the top
    # another seed, other heights; the slopes are the formula's derivatives
    assert not torch.equal(wd.height(World(kind="rough", height=0.7, wavelength=2.5, seed=12),
                                     x, y, L), h)
    _, hx, hy = wd.rough_height(world, x, y, L)
    eps = 1e-7
    numeric = (wd.height(world, x + eps, y, L) - wd.height(world, x - eps, y, L)) / (2 * eps)
    inside = ((x / (2.5 * L)) % 1 - 0.5).abs() < 0.49  # away from the cells' edges
    torch.testing.assert_close(hx[inside], numeric[inside], rtol=1e-5, atol=1e-9)


def test_the_staircase_and_the_slope_have_the_heights_they_say():
    steps = World(kind="steps", rise=0.5, run=3.0, start=1.0)
    x = torch.tensor([-1.0, 0.5, 1.5, 3.9, 4.1, 10.1]) * L
    torch.testing.assert_close(wd.height(steps, x, x, L),
                               torch.tensor([0.0, 0.0, 0.5, 0.5, 1.0, 2.0]) * L)
    slope = World(kind="slope", angle=20.0)
    torch.testing.assert_close(wd.height(slope, x, x, L), x * math.tan(math.radians(20.0)))


def test_the_flat_floors_fitness_is_bit_identical_to_before_the_worlds():
    """Fitness of 12 random R=5 bodies under VX1 and VX2 as the code before worlds gave
    them (tests/physics/data/flat_fitness.json, written by each backend at commit
    38e8bd3), from the default config and from the flat task spelt out."""
    golden = json.loads((Path(__file__).parent / "data" / "flat_fitness.json").read_text())
    robots = random_robots(12, grid=(5, 5, 5), seed=7)
    for backend, presets in golden.items():  # (the two backends differ in the last bits)
        for preset, values in presets.items():
            expected = torch.tensor([float.fromhex(v) for v in values], dtype=torch.float32)
            base = ts.SimConfig(voxelyze=preset, settle_time=0.2, cycles=3.0, backend=backend)
            for cfg in (base, base.replace(world={"kind": "flat"}, friction="preset",
                                           fitness="xy")):
                got = ts.simulate(robots, cfg).fitness
                assert torch.equal(got, expected), (preset, backend, got - expected)


def test_bad_worlds_and_frictions_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="world.kind: must be one of"):
        ts.SimConfig(world={"kind": "moon"})
    with pytest.raises(ValueError, match=r"world.angle: must be in \(-60, 60\)"):
        ts.SimConfig(world={"kind": "slope", "angle": 75})
    with pytest.raises(ValueError, match="world.rise: must be > 0"):
        ts.SimConfig(world={"kind": "steps", "rise": 0})
    with pytest.raises(ValueError, match="world.hieght: unknown setting"):
        ts.SimConfig(world={"kind": "rough", "hieght": 1})
    with pytest.raises(ValueError, match="friction: must be one of"):
        ts.SimConfig(friction="sticky")
    with pytest.raises(ValueError, match="needs floor=True"):
        ts.SimConfig(world="slope", floor=False)
    with pytest.raises(ValueError, match="lattice model has only the flat floor"):
        ts.SimConfig(model="lattice", world="rough")


def test_a_vxa_file_refuses_what_vx1_cannot_say(tmp_path):
    robots = random_robots(1, grid=(3, 3, 3), seed=1)
    with pytest.raises(ValueError, match="world: a VXA file has only VoxCad's flat floor"):
        ts.save_vxa(tmp_path / "a.vxa", robots, ts.SimConfig(world="steps"))
    with pytest.raises(ValueError, match="friction: VoxCad has VX1's floor friction only"):
        ts.save_vxa(tmp_path / "a.vxa", robots, ts.SimConfig(friction="stick_slip"))
    with pytest.raises(ValueError, match="fitness: VoxCad's fitness file"):
        ts.save_vxa(tmp_path / "a.vxa", robots, ts.SimConfig(fitness="lift"))
    assert ts.save_vxa(tmp_path / "b.vxa", robots, ts.SimConfig()).is_file()
