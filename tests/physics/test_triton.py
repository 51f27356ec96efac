"""The fused Triton kernel equals the eager reference.

On a machine with a GPU these run the compiled kernel on CUDA; without one, the same
kernel runs in Triton's CPU interpreter (see tests/conftest.py), which is slow, so the
runs here are a few dozen to a hundred steps.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import L, block, random_robots, robots
from torchsoft.physics import simulate as sim
from torchsoft.physics.lattice import model as lattice_model
from torchsoft.physics.lattice.lattice import build_lattice
from torchsoft.physics.lattice.model import _stepper

pytest.importorskip("triton", reason="triton is not installed (pip install -e '.[gpu]')")
DEVICE = "cuda" if torch.cuda.is_available() else "cpu"


def _mixed_robots() -> ts.Robots:
    """A body with hard voxels and a muscle layer, plus three random bodies, one grid."""
    material = torch.zeros(4, 4, 3, dtype=torch.long)
    material[:3, :3, :2] = block(3, 3, 2)
    material[1, 1, 1] = 3
    material[0, :3, 1] = 2
    first = robots(material, frequency=6.0)
    rest = random_robots(3, (4, 4, 3), seed=11)
    return ts.Robots(material=torch.cat([first.material, rest.material]),
                     phase=torch.cat([first.phase, rest.phase]),
                     frequency=torch.cat([first.frequency, rest.frequency]))


def _lattice(bots: ts.Robots, cfg: ts.SimConfig, backend: str):
    cfg = cfg.replace(backend=backend, device=DEVICE if backend == "triton" else "cpu")
    return build_lattice(bots, cfg), cfg


def _disturbed(lat) -> tuple[torch.Tensor, torch.Tensor]:
    """Rest positions and zero velocities plus random noise on every node with mass."""
    g = torch.Generator().manual_seed(5)
    shape, dtype = lat.rest_x.shape, lat.rest_x.dtype
    has_mass = (lat.mass > 0).cpu()
    x = lat.rest_x.cpu() + 0.03 * L * torch.randn(shape, generator=g, dtype=torch.float64).to(dtype)
    v = 0.02 * torch.randn(shape, generator=g, dtype=torch.float64).to(dtype)
    return torch.where(has_mass, x, lat.rest_x.cpu()), v * has_mass


def _advance(lat, cfg, x, v, frozen, n):
    """x, v (on the CPU) advanced by n steps from step 0 with cfg's backend."""
    dev = cfg.torch_device
    x, v = _stepper(lat, cfg, cfg.backend)(x.to(dev).clone(), v.to(dev).clone(),
                                           frozen.to(dev), 0, n)
    return x.cpu(), v.cpu()


def test_triton_kernel_equals_the_eager_reference():
    bots = random_robots(4, (5, 4, 3), seed=8)
    # ~50 steps (the interpreter takes about a second a step on a 2-core CPU)
    cfg = ts.SimConfig(model="lattice",
                       cycles=0.1, settle_time=0.02, dtype="float64", check_every=16)
    eager = ts.simulate(bots, cfg.replace(backend="eager"), record_every=25)
    fast = ts.simulate(bots, cfg.replace(backend="triton", device=DEVICE), record_every=25)
    assert int(eager.steps.min()) > 48  # several launches (check_every), across the settle
    torch.testing.assert_close(fast.fitness.cpu(), eager.fitness, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(fast.trace.nodes.cpu(), eager.trace.nodes, rtol=1e-10,
                               atol=1e-10 * L)
    assert (eager.fitness.abs() > 1e-3).all()  # the robots really moved


@pytest.mark.parametrize("dtype, tol", [("float64", 1e-10), ("float32", 2e-4)])
def test_triton_kernel_on_a_slope_with_hard_voxels_and_frozen_and_finished_robots(dtype, tol):
    # Every settle ends within the 48 steps, the random robots end within them too (the
    # hard one, with its shorter time step, does not), and robot 2 is frozen.
    cfg = ts.SimConfig(model="lattice",
                       dtype=dtype, settle_time=0.003, cycles=0.1, gravity=(7.0, 2.0, -6.5))
    bots = _mixed_robots()
    frozen = torch.tensor([False, False, True, False])
    lat, ref_cfg = _lattice(bots, cfg, "eager")
    x0, v0 = _disturbed(lat)
    x_ref, v_ref = _advance(lat, ref_cfg, x0, v0, frozen, 48)
    x, v = _advance(*_lattice(bots, cfg, "triton"), x0, v0, frozen, 48)
    ends = lat.end_steps.tolist()
    assert int(lat.settle_steps.max()) < 48 and max(ends[1:]) < 48 < ends[0]
    torch.testing.assert_close(x, x_ref, rtol=tol, atol=tol * L)
    # Velocities only of the robot still running: at a zero time step the reference
    # still lets friction act on v (never on x), a kernel that stops early does not.
    torch.testing.assert_close(v[..., 0], v_ref[..., 0], rtol=tol, atol=tol)
    assert torch.equal(x[..., 2], x0[..., 2])  # frozen: not moved at all
    assert not torch.equal(x[..., 0], x0[..., 0])


def test_a_robot_alone_equals_the_same_robot_in_a_triton_batch():
    bots = random_robots(5, (4, 3, 3), seed=2)
    cfg = ts.SimConfig(model="lattice", settle_time=0.005, cycles=1.0)
    lat, tcfg = _lattice(bots, cfg, "triton")
    x0, v0 = _disturbed(lat)
    frozen = torch.zeros(5, dtype=torch.bool)
    together, _ = _advance(lat, tcfg, x0, v0, frozen, 15)
    one = torch.tensor([3], device=lat.dt.device)
    alone, _ = _advance(lat.take(one), tcfg, x0[..., 3:4], v0[..., 3:4], frozen[:1], 15)
    assert torch.equal(alone, together[..., 3:4])
    assert not torch.equal(alone, x0[..., 3:4])


def test_triton_on_the_cpu_needs_the_interpreter(monkeypatch):
    monkeypatch.delenv("TRITON_INTERPRET", raising=False)
    with pytest.raises(ValueError, match="^backend: 'triton' runs on CUDA"):
        sim.resolve_backend(ts.SimConfig(model="lattice", backend="triton"))
    monkeypatch.setattr(lattice_model, "_triton_installed", lambda: False)
    with pytest.raises(ValueError, match="^backend: 'triton' needs the triton package"):
        sim.resolve_backend(ts.SimConfig(model="lattice", backend="triton"))


def test_the_kernel_compiles_for_an_h100_in_registers():
    # Ahead-of-time compilation needs no GPU; the interpreter must be off for it.
    env = {k: v for k, v in os.environ.items() if k != "TRITON_INTERPRET"}
    script = Path(__file__).resolve().parents[2] / "scripts" / "triton_compile.py"
    out = subprocess.run([sys.executable, str(script), "--cases",
                          "5:float32,10:float32,5:float64"],
                         env=env, capture_output=True, text=True, check=True).stdout
    report = json.loads(out)
    assert [(r["R"], r["dtype"]) for r in report] == [(5, "float32"), (10, "float32"),
                                                      (5, "float64")]
    for case in report[:2]:
        # One lane per thread, 256 threads: at most 128 registers lets two programs
        # share an SM's 64 K registers; spills would go through local memory.
        assert case["registers"] <= 128 and case["spill_stores_bytes"] == 0, case


def test_triton_stepping_never_waits_for_the_device(monkeypatch):
    # The host side of a launch must not read device values (that would stall the GPU
    # at every launch). The kernel itself is replaced by a recorder here.
    from torchsoft.physics.lattice import triton_step

    cfg = ts.SimConfig(model="lattice", backend="triton", device=DEVICE)
    lat = build_lattice(random_robots(3, (3, 3, 3)), cfg)
    stepper = triton_step.TritonStepper(lat, cfg)
    launches = []

    class Recorder:
        def __getitem__(self, grid):
            return lambda *args, **kwargs: launches.append((grid, args, kwargs))

    monkeypatch.setattr(triton_step, "_steps", Recorder())
    x, v = lat.rest_x.clone(), torch.zeros_like(lat.rest_x)
    frozen = torch.zeros(3, dtype=torch.bool, device=lat.dt.device)

    def forbidden(*args, **kwargs):
        raise AssertionError("host sync in the launch path")

    for name in ("item", "tolist", "__bool__", "__int__", "__float__"):
        monkeypatch.setattr(torch.Tensor, name, forbidden)
    stepper.advance(x, v, frozen, 256, 256)
    monkeypatch.undo()
    (grid, args, kwargs), = launches
    assert grid == (stepper._programs,) and kwargs["BLOCK"] == triton_step.BLOCK
    assert all(not isinstance(a, torch.Tensor) or a.device == x.device for a in args)


def test_a_bad_launch_shape_is_a_clear_error():
    from torchsoft.physics.lattice.triton_step import TritonStepper

    cfg = ts.SimConfig(model="lattice", backend="triton", device=DEVICE)
    lat = build_lattice(random_robots(1, (2, 2, 2)), cfg)
    with pytest.raises(ValueError, match=r"^block \(TORCHSOFT_TRITON_BLOCK\): must be a power"):
        TritonStepper(lat, cfg, block=100)
    with pytest.raises(ValueError, match=r"^warps \(TORCHSOFT_TRITON_WARPS\): must be one of"):
        TritonStepper(lat, cfg, warps=3)


@pytest.mark.parametrize("backend", ["auto", "triton"])
def test_auto_falls_back_to_eager_when_the_kernel_cannot_build(monkeypatch, backend):
    from torchsoft.physics.lattice import triton_step

    def broken(self, *args):
        raise RuntimeError("no kernel today")

    monkeypatch.setattr(triton_step.TritonStepper, "advance", broken)
    monkeypatch.setattr(lattice_model, "_triton_failed", False)
    cfg = ts.SimConfig(model="lattice", backend=backend, device=DEVICE)
    lat = build_lattice(random_robots(2, (3, 3, 3)), cfg)
    x, v = lat.rest_x.clone(), torch.zeros_like(lat.rest_x)
    frozen = torch.zeros(2, dtype=torch.bool, device=x.device)
    advance = _stepper(lat, cfg, "triton")
    if backend == "triton":  # asked for by name: the error surfaces
        with pytest.raises(RuntimeError, match="no kernel today"):
            advance(x, v, frozen, 0, 10)
        return
    with pytest.warns(RuntimeWarning, match="running the eager tensor path instead"):
        x1, _ = advance(x.clone(), v.clone(), frozen, 0, 10)
    x2, _ = _stepper(lat, cfg.replace(backend="eager"), "eager")(x.clone(), v.clone(), frozen,
                                                                 0, 10)
    assert torch.equal(x1, x2) and not torch.equal(x1, x)
    assert lattice_model._triton_failed  # later simulations on CUDA go straight to eager
