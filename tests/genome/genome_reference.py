"""Slow, obvious references for the genome tests: per-network evaluation, cycle check."""

from __future__ import annotations

import numpy as np
import torch

from torchsoft.genome.cppn import EMPTY_SLOT, INPUT_SLOT, grid_inputs
from torchsoft.genome.operators import HostNet


def reference_outputs(net: HostNet, resolution: int) -> np.ndarray:
    """A plain per-network evaluation: recursion from each output, float64 numpy.

    Returns:
        [O, G] outputs.
    """
    inputs = grid_inputs(resolution).double().numpy()
    memo: dict[int, np.ndarray] = {}

    def value(j: int) -> np.ndarray:
        if j in memo:
            return memo[j]
        if net.func[j] == INPUT_SLOT:
            out = inputs[j]
        else:
            x = np.zeros(inputs.shape[1])
            for s, d, w in net.edges:
                if d == j:
                    x = x + w * value(s)
            f = net.func[j]
            x = [x, np.sin(x), np.abs(x), -np.abs(x), x**2, -(x**2), np.sqrt(np.abs(x)),
                 -np.sqrt(np.abs(x))][f]
            out = 2.0 / (1.0 + np.exp(-x)) - 1.0
        memo[j] = out
        return out

    assert all(f != EMPTY_SLOT for f in net.func[5:5 + net.n_outputs])
    return np.stack([value(5 + o) for o in range(net.n_outputs)])


def has_cycle(net: HostNet) -> bool:
    children: dict[int, list[int]] = {}
    for s, d, _ in net.edges:
        children.setdefault(s, []).append(d)
    state: dict[int, int] = {}

    def visit(j: int) -> bool:
        state[j] = 1
        for c in children.get(j, []):
            if state.get(c) == 1 or (state.get(c) is None and visit(c)):
                return True
        state[j] = 2
        return False

    return any(state.get(j) is None and visit(j) for j in list(children))


def generators(seeds: list[int]) -> list[torch.Generator]:
    return [torch.Generator().manual_seed(s) for s in seeds]
