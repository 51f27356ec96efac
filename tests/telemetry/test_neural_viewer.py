"""The viewer's closed-loop controller (controller 'neural'): gaits shade muscles by the
network's output, and the best morphology marks the voxels that touch the floor."""

from __future__ import annotations

import numpy as np
import torch

import torchsoft as ts
from tests.telemetry.test_recording import chunks, generations
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings
from torchsoft.telemetry.neural import floor_contacts, output_shades, touch_pads
from torchsoft.telemetry.voxels import read_gait, simulate_gaits
from torchsoft.types import MUSCLE


def test_floor_contacts_are_the_lowest_layer_and_pads_sit_under_them():
    material = np.zeros((3, 2, 4), dtype=np.uint8)
    material[0, 0, 1] = material[2, 1, 1] = 2  # the lowest layer is z = 1
    material[1, :, 2] = 1
    touching = floor_contacts(material)
    assert np.argwhere(touching).tolist() == [[0, 0, 1], [2, 1, 1]]
    centers, half, colors = touch_pads(material, 0.01)
    assert np.allclose(centers, [[0.005, 0.005, 0.01], [0.025, 0.015, 0.01]])
    assert np.all(half[:, 2] < 0.1 * 0.01) and colors.shape == (2, 3)
    assert not floor_contacts(np.zeros((2, 2, 2), dtype=np.uint8)).any()


def test_a_neural_gait_shades_each_muscle_by_its_networks_output():
    material = torch.full((1, 2, 2, 2), MUSCLE)
    material[0, 0] = 1
    w = torch.zeros(1, 2, 2, 2, 16)
    w[..., 1] = 1.0  # CPG -> h1 -> out
    w[..., 14] = 1.0
    robots = ts.Robots(material=material, phase=torch.zeros(material.shape),
                       frequency=torch.full((1,), 10.0), synapses=w)
    sim = ts.SimConfig(settle_time=0.0, cycles=1.0)
    res = simulate_gaits(robots, sim, 20)
    gait = read_gait(res, 0, robots, sim)
    present = robots.material[0].numpy() > 0
    muscle = robots.material[0].numpy()[present] == MUSCLE
    out = res.trace.outputs[:, 0].numpy()[:, present][:, muscle]
    keep = np.concatenate([[True], np.diff(res.trace.time[:, 0].numpy()) > 0])
    assert np.array_equal(gait.colors[:, muscle], output_shades(out[keep], sim.amplitude))
    assert len({tuple(c) for c in gait.colors[:, muscle].reshape(-1, 3)}) > 2  # it changes


def test_a_neural_runs_recording_has_touch_pads_and_gaits(tmp_path):
    s = EvolveSettings(seed=3, trials=1, generations=2, population=3, checkpoint_every=2,
                       resolution=3, sim={"settle_time": 0.05, "cycles": 1.0},
                       genome={"controller": "neural"},
                       log=LogSettings(progress="off", gait_every=2, gait_frames=6))
    run_evolution(s, tmp_path)
    cs = chunks(tmp_path / "trial-3.rrd")
    assert generations(cs["/best/touch"]) == generations(cs["/best/morphology"])
    assert any(p.startswith("/gait/gen-000002/body") for p in cs)
