"""Device plumbing: dtypes, no host syncs in the stepping loop, CUDA equals CPU (both
the Triton kernel and the eager tensor ops)."""

from __future__ import annotations

import importlib.util

import pytest
import torch

import torchsoft as ts
from tests.physics.helpers import random_robots
from torchsoft.physics.lattice.lattice import build_lattice
from torchsoft.physics.lattice.model import _stepper

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
TRITON = pytest.param("triton", marks=pytest.mark.skipif(
    importlib.util.find_spec("triton") is None,
    reason="triton is not installed (pip install -e '.[gpu]')"))


@pytest.mark.parametrize("dtype, torch_dtype", [("float32", torch.float32),
                                                 ("float64", torch.float64)])
def test_results_come_in_the_requested_dtype(dtype, torch_dtype):
    res = ts.simulate(random_robots(2, (3, 3, 3)), ts.SimConfig(model="lattice",
                                                                dtype=dtype, cycles=1.0,
                                                                settle_time=0.05))
    assert res.fitness.dtype == torch_dtype and res.voxel_centers.dtype == torch_dtype


def test_eager_stepping_never_waits_for_the_device(monkeypatch):
    # On CUDA a .item(), bool() or .tolist() in the step loop would stall the GPU every
    # step. Forbid them while the eager backend advances 20 steps.
    cfg = ts.SimConfig(model="lattice", backend="eager")
    lat = build_lattice(random_robots(3, (3, 3, 3)), cfg)
    advance = _stepper(lat, cfg, "eager")
    x, v = lat.rest_x.clone(), torch.zeros_like(lat.rest_x)
    frozen = torch.zeros(3, dtype=torch.bool)

    def forbidden(*args, **kwargs):
        raise AssertionError("host sync inside the step loop")

    for name in ("item", "tolist", "__bool__", "__int__", "__float__"):
        monkeypatch.setattr(torch.Tensor, name, forbidden)
    x, v = advance(x, v, frozen, 0, 20)
    monkeypatch.undo()
    assert torch.isfinite(x).all() and (x != lat.rest_x).any()


@cuda
@pytest.mark.parametrize("backend", [TRITON, "eager"])
def test_cuda_matches_the_cpu_kernel(backend):
    bots = random_robots(40, (5, 5, 5), seed=3)
    cfg = ts.SimConfig(model="lattice", cycles=2.0, settle_time=0.2, dtype="float64")
    cpu = ts.simulate(bots, cfg)
    gpu = ts.simulate(bots, cfg.replace(device="cuda", backend=backend))
    assert gpu.fitness.device.type == "cuda"
    torch.testing.assert_close(gpu.fitness.cpu(), cpu.fitness, rtol=1e-8, atol=1e-10)
    torch.testing.assert_close(gpu.voxel_centers.cpu(), cpu.voxel_centers, rtol=1e-8,
                               atol=1e-12, equal_nan=True)


@cuda
@pytest.mark.parametrize("backend", [TRITON, "eager"])
def test_cuda_float32_batch_invariance_within_tolerance(backend):
    bots = random_robots(30, (4, 4, 4), seed=4)
    cfg = ts.SimConfig(model="lattice", cycles=2.0, settle_time=0.1, device="cuda", backend=backend)
    together = ts.simulate(bots, cfg)
    alone = ts.simulate(bots[7], cfg)
    torch.testing.assert_close(alone.fitness, together.fitness[7:8], rtol=1e-4, atol=1e-5)


def test_native_backend_refuses_cuda():
    if torch.cuda.is_available():
        with pytest.raises(ValueError, match="^backend: 'native' runs on the CPU"):
            ts.simulate(random_robots(1, (2, 2, 2)), ts.SimConfig(model="lattice",
                                                                  device="cuda", backend="native"))
    else:
        with pytest.raises(ValueError, match="^device:"):
            ts.SimConfig(model="lattice", device="cuda", backend="native")
