"""A stable morphology id: a hash of the voxel labels (the history, README "Outputs").

The original code hashed a string of the labels with md5. Here the hash is
computed with tensor integer arithmetic, so it is the same on CPU and GPU, from run
to run and whatever the batch (Python's `hash()` is salted per process and is not
used). Two polynomial hashes modulo the primes 2^31-1 and 2^31-19 over the C-order
labels, with the grid's shape mixed in, are joined into one non-negative 62-bit id:

    h_k = (sum_i (label_i + 1) * P_k^i  +  shape_code * P_k^G) mod M_k
    id  = h_1 * 2^31 + h_2

Every term is below 2^34, so the int64 sums are exact for grids up to 2^29 cells.
"""

from __future__ import annotations

import functools

import torch

from torchsoft.types import Tensor

_MODULI = (2_147_483_647, 2_147_483_629)
_BASES = (1_000_003, 916_132_831)


@functools.lru_cache(maxsize=16)
def _powers(cells: int) -> Tensor:
    """[2, G+1] int64: P_k^i mod M_k for i = 0..G."""
    rows = []
    for m, p in zip(_MODULI, _BASES, strict=True):
        row = [1] * (cells + 1)
        for i in range(1, cells + 1):
            row[i] = row[i - 1] * p % m
        rows.append(row)
    return torch.tensor(rows, dtype=torch.long)


def morph_id(material: Tensor) -> Tensor:
    """A stable id of each grid of voxel labels (a hash; not cryptographic).

    Args:
        material: [B, X, Y, Z] int, material codes 0..3.

    Returns:
        [B] int64 in [0, 2^62), equal for equal label grids of the same shape.
    """
    if material.dim() != 4:
        raise ValueError(f"material: expected shape [B, X, Y, Z], got {list(material.shape)}")
    b, x, y, z = material.shape
    cells = x * y * z
    pw = _powers(cells).to(material.device)  # [2, G+1]
    labels = material.reshape(b, cells).long() + 1  # [B, G]
    shape_code = (x * 1_000_003 + y) * 1_000_003 + z
    ids = []
    for k, m in enumerate(_MODULI):
        h = (labels * pw[k, :cells]).sum(1) + (shape_code % m) * pw[k, cells]
        ids.append(h % m)
    return ids[0] * (1 << 31) + ids[1]
