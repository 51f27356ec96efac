"""The closed-loop controller: a small recurrent network in every voxel.

After the authors' neural-network variant of the paper's simulator (Cheney et al. 2018,
side note; voxcad-code-2014_neuralNet/Voxelyze/VXS_Voxel.cpp and VX_Sim.cpp, and
cppn/mainSoftbotTwoNetworks_neuralNet.py). Every voxel, passive or muscle, runs

    n0 = 1                                   bias
    n1 = sin(2 pi t / T)                     the CPG, T the actuation period
    n2 = +1 if the voxel penetrates the floor, else -1        touch
    n3 = mean of its bonded neighbours' previous outputs      local output

    h1 <- tanh(sum_i n_i w[i]   + h2 w[8] + h1 w[10] + out w[12])
    h2 <- tanh(sum_i n_i w[4+i] + h1 w[9] + h2 w[11] + out w[13])
    out <- tanh(h1' w[14] + h2' w[15])

with the previous h1, h2 and out on the right, each sum added in the order written. The
network updates when t - t_last >= T / UPDATES_PER_CYCLE (t_last starts at -999 s, so it
updates at t = 0 first). A muscle's rest-size factor is 1 + amplitude * out from t = 0;
passive voxels compute outputs (their neighbours read them) but do not actuate.

The synapse matrix ([..., 16], entries in {-1, 0, +1}, the simulator's indices) comes
from the controller CPPN's 32 outputs per cell: w[i] = +1 if weight output i > 0, else
-1, when presence output 16 + i > 0 or i >= 14 (hidden -> out is always present); 0 where
absent. The period is fixed: FREQUENCY = 10 Hz (the authors' ``actuationsPerSecond``).

Deviations, all documented in docs/neural.md: the CPG is sin(2 pi frac(f t)) with the
exact pi (the authors' code: 2 * 3.1415926f * t / T); a voxel without bonds reads
local output 0 (the authors' code divides 0 by 0); tanh is :func:`tanh_exact`.

This module holds the reference formulas on tensors of any shape; physics/beam/neural.py
lays them out on the beam model's cells and the native kernel repeats them bit for bit.
"""

from __future__ import annotations

import torch

from torchsoft.exact import EXPM1_OVER_R, INV_LN2, LN2_HI, LN2_LO, pow2, series
from torchsoft.types import Tensor

N_SYNAPSES = 16
N_OUTPUTS = 2 * N_SYNAPSES  # the controller CPPN: 16 weights, then 16 presences
ALWAYS_PRESENT = (14, 15)  # hidden -> out
FREQUENCY = 10.0  # Hz, the CPG's (and the evaluation's) actuation frequency
UPDATES_PER_CYCLE = 5
NEVER = -999.0  # t_last before the first update, seconds (VX_Sim::ResetSimulation)

# tanh_exact: exp(2|x|) as 2^k exp(r), |r| <= ln(2)/2, exp(r) by its series to r^17
_TANH_CLIP = 20.0  # tanh(20) = 1 - 8.5e-18: 1.0 in float64


def synapses_from_outputs(control_out: Tensor, resolution: int) -> Tensor:
    """The synapse matrix from the controller CPPN's outputs.

    Args:
        control_out: [B, 32, G] outputs (16 weights, then 16 presences), G = R^3.
        resolution: R.

    Returns:
        [B, R, R, R, 16] float32, entries -1, 0 or +1.
    """
    b = control_out.shape[0]
    weight = torch.where(control_out[:, :N_SYNAPSES] > 0, 1.0, -1.0)  # [B, 16, G]
    present = control_out[:, N_SYNAPSES:N_OUTPUTS] > 0
    present[:, list(ALWAYS_PRESENT)] = True
    w = torch.where(present, weight, 0.0).to(torch.float32)
    return w.permute(0, 2, 1).reshape(b, resolution, resolution, resolution, N_SYNAPSES)


def update_interval(frequency: Tensor) -> Tensor:
    """[B] float64 seconds between network updates, T / 5 = (1 / f) / 5."""
    return (1.0 / frequency.double()) / UPDATES_PER_CYCLE


def tanh_exact(x: Tensor) -> Tensor:
    """tanh of a float64 tensor with only +, -, *, / and exact bit operations, so that the
    native kernel's copy rounds the same way (torch.tanh and libm's differ in the last bit
    for ~1/6 of arguments). Within 3 ulp of tanh.

    tanh |x| = m / (m + 2) with m = exp(2 |x|) - 1 = 2^k (exp(r) - 1) + (2^k - 1),
    k = floor(2|x| / ln 2 + 1/2), r = 2|x| - k ln 2 (ln 2 in two parts), and
    exp(r) - 1 = r (1 + r/2 + r^2/6 + ...), so small |x| keep their relative precision;
    |x| is clipped to 20 (NaN reads as 20).
    """
    a = torch.abs(x)
    a = torch.where(a < _TANH_CLIP, a, _TANH_CLIP)  # NaN -> the clip too (as in C++)
    t = 2.0 * a
    k = torch.floor(t * INV_LN2 + 0.5)
    r = (t - k * LN2_HI[torch.float64]) - k * LN2_LO[torch.float64]
    scale = pow2(k, torch.float64)
    m = scale * (r * series(r, EXPM1_OVER_R)) + (scale - 1.0)
    y = m / (m + 2.0)
    return torch.where(x < 0, -y, y)


def network_step(w: Tensor, cpg: Tensor, touch: Tensor, local: Tensor, hidden1: Tensor,
                 hidden2: Tensor, output: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """One update of every voxel's network (float64 throughout).

    Args:
        w: [16, ...] synapses (the simulator's indices), broadcasting against the rest.
        cpg: sin(2 pi t / T); touch: +1 or -1; local: the mean of the bonded neighbours'
            previous outputs; hidden1, hidden2, output: the previous values.

    Returns:
        the new hidden1, hidden2, output.
    """
    inputs = (1.0, cpg, touch, local)
    in1 = inputs[0] * w[0]
    in2 = inputs[0] * w[4]
    for i in range(1, 4):
        in1 = in1 + inputs[i] * w[i]
        in2 = in2 + inputs[i] * w[4 + i]
    in1 = in1 + hidden2 * w[8]
    in2 = in2 + hidden1 * w[9]
    in1 = in1 + hidden1 * w[10]
    in2 = in2 + hidden2 * w[11]
    in1 = in1 + output * w[12]
    in2 = in2 + output * w[13]
    h1, h2 = tanh_exact(in1), tanh_exact(in2)
    return h1, h2, tanh_exact(h1 * w[14] + h2 * w[15])
