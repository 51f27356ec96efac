"""Fitness functions: the built-ins against mechanics, and custom ones from Python."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import random_robots
from torchsoft.physics.fitness import Trajectory, distance, lift

G, L = 9.81, 0.01


def air_time(tr: Trajectory) -> torch.Tensor:
    """Seconds of the measured samples with no voxel near the ground (a custom fitness,
    imported by name in a test below)."""
    step = torch.diff(tr.time, dim=1, prepend=tr.time[:, :1])
    return ((tr.touching == 0) & tr.measured).double().mul(step).sum(1)


def test_a_ballistic_bodys_jump_height_is_v_squared_over_2g():
    """A voxel thrown up at v0 with no floor and no drag: its centre of mass rises
    v0^2 / (2 g) above where it was at the settle's end (t = 0 here), to within the
    integrator's one step."""
    from torchsoft.physics.beam.model import BeamModel
    from torchsoft.physics.simulate import _run

    cfg = ts.SimConfig(floor=False, backend="eager", amplitude=0.0, settle_time=0.0,
                       cycles=1.2, global_damping=0.0, dtype="float64", sample_every=1)
    robots = ts.Robots(material=torch.full((1, 1, 1, 1), 2), phase=torch.zeros(1, 1, 1, 1),
                       frequency=torch.tensor([1.0]))
    model = BeamModel.build(robots, cfg)
    state = model.rest_state()
    v = state.v.clone()
    for v0 in (0.5, 2.0):
        # the voxel, not its padding cells: straight up, it passes exactly through the
        # place of the padding cell above it (a masked link's chord along -x)
        v[2] = torch.where(model.body.present, v0, 0.0)
        out = _run(model, cfg, None, None, lift, state=dataclasses.replace(state, v=v))
        h, dt = float(out["fitness"][0]) * L, float(model.dt[0])
        assert h == pytest.approx(v0 * v0 / (2 * G), abs=v0 * dt), v0  # within a step
        # and exactly the semi-implicit Euler peak: the sum of (v0 - n g dt) dt while > 0
        n = math.floor(v0 / (G * dt))
        assert h == pytest.approx(n * v0 * dt - G * dt * dt * n * (n + 1) / 2, abs=1e-12)


def test_the_built_in_distance_as_a_function_is_the_default_bit_for_bit():
    robots = random_robots(6, grid=(4, 4, 4), seed=2)
    cfg = ts.SimConfig(settle_time=0.1, cycles=2.0)
    assert torch.equal(ts.simulate(robots, cfg).fitness,
                       ts.simulate(robots, cfg, fitness=distance).fitness)


def test_climb_is_the_height_gained_and_lift_its_highest_rise():
    robots = random_robots(6, grid=(4, 4, 4), seed=4)
    cfg = ts.SimConfig(settle_time=0.1, cycles=2.0, sample_every=1)
    res = ts.simulate(robots, cfg)
    climb = ts.simulate(robots, cfg.replace(fitness="climb")).fitness
    torch.testing.assert_close(climb, res.displacement[:, 2].float())
    high = ts.simulate(robots, cfg.replace(fitness="lift")).fitness
    assert (high >= 0).all() and (high >= climb - 1e-6).all()


def test_a_custom_fitness_sees_the_trajectory_and_scores_each_robot():
    robots = random_robots(5, grid=(4, 4, 4), seed=5)
    cfg = ts.SimConfig(settle_time=0.1, cycles=2.0)
    seen = {}

    def height_at_end(tr: Trajectory) -> torch.Tensor:
        seen["tr"] = tr
        return tr.com_end[:, 2] / tr.voxel_size

    res = ts.simulate(robots, cfg, fitness=height_at_end)
    tr = seen["tr"]
    B, S = 5, tr.time.shape[1]
    assert tr.com.shape == (B, S, 3) and tr.touching.shape == (B, S) and S > 10
    assert tr.voxel_centers.shape == (B, 4, 4, 4, 3) and tr.present.shape == (B, 4, 4, 4)
    assert torch.equal(tr.present, robots.present)
    # samples every sample_every steps, measured from each robot's settle end to its end
    steps = torch.round(tr.time / res.dt.double()[:, None]).long()
    assert (steps[:, 1:] - steps[:, :-1] <= cfg.sample_every).all()
    first = tr.measured.float().argmax(1)
    assert (tr.time[torch.arange(B), first] >= cfg.settle_time - 1e-9).all()
    torch.testing.assert_close(tr.com[torch.arange(B), -1], tr.com_end)
    assert (tr.touching[:, 0] > 0).all()  # everyone starts on the floor
    # the fitness is each robot's own: the same robot alone scores the same
    alone = ts.simulate(robots[2:3], cfg, fitness=height_at_end).fitness
    assert torch.equal(alone, res.fitness[2:3])


def test_a_custom_fitness_by_name_runs_through_simconfig():
    robots = random_robots(4, grid=(4, 4, 4), seed=6)
    cfg = ts.SimConfig(settle_time=0.1, cycles=2.0,
                       fitness="tests.physics.test_fitness:air_time")
    res = ts.simulate(robots, cfg)
    direct = ts.simulate(robots, cfg.replace(fitness="xy"), fitness=air_time)
    assert torch.equal(res.fitness, direct.fitness) and (res.fitness >= 0).all()


def test_bad_fitnesses_are_refused_in_one_line():
    with pytest.raises(ValueError, match="fitness: must be one of"):
        ts.SimConfig(fitness="speed")
    with pytest.raises(ValueError, match="fitness: cannot import 'nope.mod:f'"):
        ts.SimConfig(fitness="nope.mod:f")
    robots = random_robots(3, grid=(3, 3, 3), seed=1)
    cfg = ts.SimConfig(settle_time=0.05, cycles=0.5)
    with pytest.raises(ValueError, match=r"fitness: must return a \[B\] = \[3\] tensor"):
        ts.simulate(robots, cfg, fitness=lambda tr: tr.com_end)
    with pytest.raises(ValueError, match="fitness: must be a function"):
        ts.simulate(robots, cfg, fitness="xy")


def test_diverged_robots_score_minus_infinity_whatever_the_fitness():
    robots = random_robots(3, grid=(3, 3, 3), seed=1)
    cfg = ts.SimConfig(settle_time=0.05, cycles=0.5, max_strain=1e-9)  # every robot fails
    res = ts.simulate(robots, cfg, fitness=lambda tr: torch.ones(3))
    assert res.diverged.all() and (res.fitness == -math.inf).all()


def test_the_readmes_custom_fitness_example_runs():
    """The README's example, as a newcomer pastes it, prints four fitnesses."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    readme = (Path(__file__).parents[2] / "README.md").read_text()
    section = readme[readme.index("### Tasks and worlds"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len(code.strip().splitlines()) <= 12
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True).stdout
    assert re.fullmatch(r"tensor\(\[[^\]]*\]\)\n", out) and out.count(".") == 4, out
