"""Host-side rows of N networks: the editable numpy copy of a padded CPPN batch.

It sits between the tensors that `cppn` evaluates and the one-network `HostNet`s
that `operators` edit: `get` and `put` move one network in or out of its row, and
`from_nets` packs many at once. The layout is `cppn`'s (node slots, then link
slots with a mask).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from torchsoft.genome.config import GenomeConfig
from torchsoft.genome.cppn import CPPN, EMPTY_SLOT
from torchsoft.genome.operators import HostNet


class HostRows:
    """Host copies of N networks as numpy arrays, read and written row by row."""

    __slots__ = ("func", "src", "dst", "weight", "mask", "n_outputs")

    def __init__(self, func, src, dst, weight, mask, n_outputs: int) -> None:
        self.func, self.src, self.dst, self.weight, self.mask = func, src, dst, weight, mask
        self.n_outputs = n_outputs

    @staticmethod
    def empty(n: int, cfg: GenomeConfig, n_outputs: int) -> HostRows:
        c, e = cfg.node_capacity, cfg.edge_capacity
        return HostRows(np.full((n, c), EMPTY_SLOT, np.int64), np.zeros((n, e), np.int64),
                        np.zeros((n, e), np.int64), np.zeros((n, e), np.float32),
                        np.zeros((n, e), bool), n_outputs)

    @staticmethod
    def from_cppn(net: CPPN, n_outputs: int) -> HostRows:
        return HostRows(*(getattr(net, f.name).cpu().numpy().copy()
                          for f in dataclasses.fields(CPPN)), n_outputs)

    def get(self, i: int) -> HostNet:
        k = np.flatnonzero(self.mask[i])
        edges = list(zip(self.src[i, k].tolist(), self.dst[i, k].tolist(),
                         self.weight[i, k].tolist(), strict=True))
        return HostNet(self.func[i].tolist(), edges, self.n_outputs, self.mask.shape[1])

    def put(self, i: int, net: HostNet) -> None:
        m = len(net.edges)
        self.func[i] = net.func
        self.src[i], self.dst[i], self.weight[i], self.mask[i] = 0, 0, 0.0, False
        if m:
            s, d, w = zip(*net.edges, strict=True)
            self.src[i, :m], self.dst[i, :m], self.weight[i, :m] = s, d, w
            self.mask[i, :m] = True

    @staticmethod
    def from_nets(nets: list[HostNet], cfg: GenomeConfig, n_outputs: int) -> HostRows:
        """Pack networks in one go (vectorised; `put` row by row is slower)."""
        rows = HostRows.empty(len(nets), cfg, n_outputs)
        if not nets:
            return rows
        rows.func[:] = [net.func for net in nets]
        counts = np.array([len(net.edges) for net in nets])
        flat = [e for net in nets for e in net.edges]
        if flat:
            links = np.array(flat, dtype=np.float64)  # [M, 3]; slots are small exact ints
            r = np.repeat(np.arange(len(nets)), counts)
            col = np.arange(len(flat)) - np.repeat(np.cumsum(counts) - counts, counts)
            rows.src[r, col] = links[:, 0].astype(np.int64)
            rows.dst[r, col] = links[:, 1].astype(np.int64)
            rows.weight[r, col] = links[:, 2].astype(np.float32)
            rows.mask[r, col] = True
        return rows

    def to_cppn(self, device: torch.device | str) -> CPPN:
        return CPPN(*(torch.from_numpy(a.copy()).to(device)
                      for a in (self.func, self.src, self.dst, self.weight, self.mask)))
