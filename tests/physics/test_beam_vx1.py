"""VX1's own rules (voxcad-code-2014, SimConfig.voxelyze 'vx1'), one step at a time, in the
eager path and the native kernel: its floor friction (step.translate_vx1), the actuation's
one-step lag (model.actuation_lag) and the size factor's floor (step.MIN_SIZE)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import PRESETS, L, block, robots
from torchsoft.physics.beam import native
from torchsoft.physics.beam.model import BeamModel

BACKENDS = ["eager", "native"] if native.available() else ["eager"]
E, M = 5e6, 1.0  # the default tissue modulus, and a voxel's mass (1e6 kg/m^3, 1 cm)


def one_step(model: BeamModel, state, k: int = 3):
    """The state after the model's step k from ``state``."""
    return model.advance(state, torch.zeros(model.body.batch_size, dtype=torch.bool), k, 1)


# -- floor friction (CVXS_Voxel::CalcFloorEffect) ---------------------------------------------

DEPTH = 1e-4  # m: the floor (2 E L = 1e5 N/m) pushes up with N = 10 N


def voxel_on_floor(backend: str, pull: float, vx: float = 0.0):
    """One passive voxel sunk DEPTH into the floor, pulled along +x by ``pull`` newtons of
    gravity, moving at vx; mu_s = 1, mu_k = 0.5, no global damping. Returns its state
    after one step, and the step dt."""
    cfg = ts.SimConfig(gravity=(pull / M, 0.0, -9.81), static_friction=1.0, kinetic_friction=0.5,
                       global_damping=0.0, dtype="float64", backend=backend, settle_time=0.0,
                       cycles=1.0)
    model = BeamModel.build(robots(block(1, 1, 1)), cfg)
    state = model.rest_state()
    x, v = state.x.clone(), state.v.clone()
    x[2, 0, 0, 0] -= DEPTH
    v[0, 0, 0, 0] = vx
    after = one_step(model, dataclasses.replace(state, x=x, v=v))
    return after, float(model.dt[0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_voxel_at_rest_is_held_while_the_pull_is_below_mu_s_n_and_else_slips_freely(backend):
    normal = 2 * E * L * DEPTH  # 10 N
    held, _ = voxel_on_floor(backend, 0.999 * normal)
    assert float(held.v[0, 0, 0, 0]) == 0.0 and float(held.x[0, 0, 0, 0]) == 0.5 * L
    assert bool(held.static[0, 0, 0, 0])
    # past mu_s N the voxel feels no friction at all in this step (VX1 applies kinetic
    # friction only to a voxel already moving)
    slips, dt = voxel_on_floor(backend, 1.001 * normal)
    assert float(slips.v[0, 0, 0, 0]) == pytest.approx(1.001 * normal * dt / M, rel=1e-12)
    assert not bool(slips.static[0, 0, 0, 0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_sliding_voxel_feels_mu_k_n_until_one_step_of_it_would_stop_it(backend):
    normal = 2 * E * L * DEPTH
    _, dt = voxel_on_floor(backend, 0.0)
    brake = 0.5 * normal * dt / M  # the speed one step of kinetic friction takes: 3.2 mm/s
    fast, _ = voxel_on_floor(backend, 2.0, vx=1.01 * brake)
    assert float(fast.v[0, 0, 0, 0]) == pytest.approx(
        1.01 * brake + (2.0 - 0.5 * normal) * dt / M, rel=1e-12)
    assert not bool(fast.static[0, 0, 0, 0])
    # mu_k N dt >= m |v|: the horizontal momentum is zeroed, and the voxel is held (the
    # 2 N pull, below mu_s N, does not move it either)
    slow, _ = voxel_on_floor(backend, 2.0, vx=0.99 * brake)
    assert float(slow.v[0, 0, 0, 0]) == 0.0 and bool(slow.static[0, 0, 0, 0])
    assert float(slow.x[0, 0, 0, 0]) == 0.5 * L


# -- actuation ----------------------------------------------------------------------------------

def muscle_pair(preset: str, backend: str, amplitude: float = 0.14, phase: float = 0.1):
    """Two muscle voxels joined along x, in vacuum, undamped, actuating from t = 0."""
    material = torch.full((2, 1, 1), 2, dtype=torch.long)
    bots = robots(material, phase=torch.full((1, 2, 1, 1), phase, dtype=torch.float64),
                  frequency=5.0)
    cfg = PRESETS[preset](floor=False, gravity=(0.0, 0.0, 0.0), internal_damping=0.0,
                          global_damping=0.0, dtype="float64", backend=backend,
                          settle_time=0.0, cycles=2.0, amplitude=amplitude,
                          self_collision=False)  # two joined voxels never collide anyway
    if preset == "vx2":
        cfg = cfg.replace(volumetric=False)  # the axial force E L^2 (e / L0), plainly
    return BeamModel.build(bots, cfg)


def axial_push(preset: str, size: float) -> float:
    """The link's force on its -x voxel at rest length L when both voxels are ``size``."""
    e = L - L * size
    return E * L * e if preset == "vx1" else E * L * L * e / (L * size)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("preset", "lag"), [("vx1", 1), ("vx2", 0)])
def test_the_size_factors_of_step_k_are_those_of_time_k_minus_the_lag(preset, lag, backend):
    # VX1 sets each voxel's size at the end of a step from that step's start time, so the
    # links of step k see s((k - 1) dt); VX2 sets it at the start, s(k dt).
    model = muscle_pair(preset, backend)
    dt = float(model.dt[0])
    for k in (1, 10, 57):
        sizes = {j: 1 + 0.14 * math.sin(2 * math.pi * (5.0 * (k - j) * dt + 0.1)) for j in (0, 1)}
        v = float(one_step(model, model.rest_state(), k).v[0, 0, 0, 0])
        assert v == pytest.approx(axial_push(preset, sizes[lag]) * dt / M, rel=1e-9), k
        assert abs(axial_push(preset, sizes[1 - lag]) * dt / M - v) > 1e-4 * abs(v)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_size_factor_below_a_tenth_is_held_at_a_tenth(preset, backend):
    # amplitude 0.95 at the trough: 1 - 0.95 = 0.05, which both Voxelyzes raise to 0.1
    # (MIN_TEMP_FACTOR); the link pulls its voxels together with the force of s = 0.1
    k, f = 10, 5.0
    probe = muscle_pair(preset, "eager")
    t = (k - (1 if preset == "vx1" else 0)) * float(probe.dt[0])
    model = muscle_pair(preset, backend, amplitude=0.95, phase=0.75 - f * t)
    dt = float(model.dt[0])
    v = float(one_step(model, model.rest_state(), k).v[0, 0, 0, 0])
    assert v == pytest.approx(axial_push(preset, 0.1) * dt / M, rel=1e-9)
    assert v > 0 and abs(v - axial_push(preset, 0.05) * dt / M) > 0.01 * v
