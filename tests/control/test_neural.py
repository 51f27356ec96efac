"""The closed-loop controller's formulas (torchsoft.control.neural) against plain Python."""

from __future__ import annotations

import math

import torch

from torchsoft.control.neural import (
    N_OUTPUTS,
    network_step,
    synapses_from_outputs,
    tanh_exact,
    update_interval,
)

ULP = 2.0**-52


def reference(w, n1, n2, n3, h1, h2, out):
    """VXS_Voxel.cpp's network in Python floats (the simulator's synapse indices)."""
    n = (1.0, n1, n2, n3)
    in1 = sum(n[i] * w[i] for i in range(4)) + h2 * w[8] + h1 * w[10] + out * w[12]
    in2 = sum(n[i] * w[4 + i] for i in range(4)) + h1 * w[9] + h2 * w[11] + out * w[13]
    h1, h2 = math.tanh(in1), math.tanh(in2)
    return h1, h2, math.tanh(h1 * w[14] + h2 * w[15])


def test_tanh_exact_is_within_a_few_ulp_of_tanh_and_odd():
    x = torch.cat([torch.linspace(-25, 25, 20001, dtype=torch.float64),
                   torch.logspace(-300, 1, 3001, dtype=torch.float64)])
    y = tanh_exact(x)
    ref = torch.tensor([math.tanh(v) for v in x.tolist()], dtype=torch.float64)
    assert float(((y - ref).abs() / ref.abs().clamp_min(1e-300)).max()) <= 4 * ULP
    assert torch.equal(tanh_exact(-x), -y)
    assert float(tanh_exact(torch.tensor(0.0, dtype=torch.float64))) == 0.0


def test_one_voxels_network_matches_the_formulas():
    g = torch.Generator().manual_seed(0)
    n = 2000
    w = torch.randint(-1, 2, (16, n), generator=g).double()
    cpg = torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1
    touch = torch.where(torch.rand(n, generator=g) < 0.5, 1.0, -1.0).double()
    local, h1, h2, out = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1
                          for _ in range(4))
    got = network_step(w, cpg, touch, local, h1, h2, out)
    for i in range(n):
        expect = reference(w[:, i].tolist(), float(cpg[i]), float(touch[i]), float(local[i]),
                           float(h1[i]), float(h2[i]), float(out[i]))
        for value, e in zip(got, expect, strict=True):
            assert abs(float(value[i]) - e) <= 1e-15


def test_every_synapse_index_reaches_its_own_term():
    # with one weight on, the output is a known function of the input it names
    inputs = dict(cpg=0.3, touch=-1.0, local=0.7, h1=0.2, h2=-0.4, out=0.6)
    for i in range(14):
        w = torch.zeros(16, 1, dtype=torch.float64)
        w[i] = 1.0
        w[14] = w[15] = 1.0
        args = {k: torch.tensor([v], dtype=torch.float64) for k, v in inputs.items()}
        got = network_step(w, args["cpg"], args["touch"], args["local"], args["h1"],
                           args["h2"], args["out"])
        expect = reference(w[:, 0].tolist(), *inputs.values())
        assert abs(float(got[2][0]) - expect[2]) <= 1e-15, i


def test_synapses_come_from_weight_signs_and_presences_with_hidden_to_out_always_on():
    g = torch.Generator().manual_seed(1)
    R = 3
    out = torch.rand((2, N_OUTPUTS, R**3), generator=g) * 2 - 1
    w = synapses_from_outputs(out, R)
    assert w.shape == (2, R, R, R, 16) and w.dtype == torch.float32
    flat = w.reshape(2, R**3, 16)
    for b in range(2):
        for c in range(R**3):
            for i in range(16):
                present = out[b, 16 + i, c] > 0 or i >= 14
                sign = 1.0 if out[b, i, c] > 0 else -1.0
                assert float(flat[b, c, i]) == (sign if present else 0.0)
    # cell c of the CPPN's grid is cell (x, y, z) = unravel(c) of the robot's
    x, y, z = 1, 2, 0
    assert torch.equal(w[0, x, y, z], flat[0, (x * R + y) * R + z])


def test_the_network_updates_five_times_a_period():
    f = torch.tensor([10.0, 5.0], dtype=torch.float64)
    assert update_interval(f).tolist() == [0.1 / 5, 0.2 / 5]
