"""The presets as data (physics/preset.py): every behaviour is read by the code, on its own.

A preset that takes one behaviour from the other Voxelyze must move the result (the code
reads that field, not which Voxelyze it is), and the native kernel must agree with the
eager path on it, as it does on the two presets themselves.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import random_robots
from torchsoft.physics import config, preset
from torchsoft.physics.preset import VX1, VX2, Preset

# The behaviours that act on a phase-controlled robot on the floor (the two neural ones are
# checked by the neural controller's tests, volumetric_stress by SimConfig's validation).
BEHAVIOURS = ("actuation_lag", "strain_over_length", "time_step", "rotation", "floor_friction",
              "contact_envelope", "link_exclusion_depth", "collision")


def test_every_field_is_documented_and_the_presets_differ_in_each():
    doc = Preset.__doc__
    for f in dataclasses.fields(Preset):
        assert f"{f.name}:" in doc, f.name
        if f.name not in ("name",):
            assert getattr(VX1, f.name) != getattr(VX2, f.name), f.name
    assert ts.SimConfig().preset is VX1 and ts.SimConfig.voxelyze2().preset is VX2


def test_a_bad_behaviour_value_names_the_field_and_the_allowed_values():
    with pytest.raises(ValueError, match=r"rotation must be one of \['first_order', 'exact'\]"):
        dataclasses.replace(VX1, name="mine", rotation="second_order")
    with pytest.raises(ValueError, match="actuation_lag must be 0 or 1"):
        dataclasses.replace(VX1, name="mine", actuation_lag=2)


@pytest.fixture
def hybrid(monkeypatch):
    """Register a preset under the name 'hybrid' for the test's duration."""
    def register(p: Preset) -> ts.SimConfig:
        monkeypatch.setitem(preset.PRESETS, "hybrid", p)
        monkeypatch.setattr(config, "VOXELYZES", (*config.VOXELYZES, "hybrid"))
        return ts.SimConfig(voxelyze="hybrid", dtype="float64", settle_time=0.03, cycles=1.0)
    return register


@pytest.mark.parametrize("behaviour", BEHAVIOURS)
def test_each_behaviour_alone_moves_the_result_and_the_kernel_follows_it(hybrid, behaviour):
    bots = random_robots(4, (3, 3, 3), seed=21, fill=0.8)
    mixed = dataclasses.replace(VX1, name="hybrid", **{behaviour: getattr(VX2, behaviour)})
    cfg = hybrid(mixed)
    base = ts.simulate(bots, cfg.replace(voxelyze="vx1", backend="eager"))
    eager = ts.simulate(bots, cfg.replace(backend="eager"))
    native = ts.simulate(bots, cfg.replace(backend="native"))
    assert not torch.equal(eager.displacement, base.displacement), behaviour  # it is read
    torch.testing.assert_close(native.displacement, eager.displacement, rtol=0, atol=1e-9)
