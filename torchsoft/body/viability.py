"""Viability of a body (Cheney et al. 2018's robot encoding, after the authors' code).

A body is viable when at least 10% of the grid's cells are filled and at least 5%
of the grid's cells are muscle. Non-viable bodies are redrawn at initialisation and
rejected as mutants. The thresholds compare counts with fraction * cells as the
original code did (12.5 -> 13 cells at R=5).
"""

from __future__ import annotations

import math

from torchsoft.types import MUSCLE, Tensor


def is_viable(material: Tensor, *, min_filled: float = 0.10, min_muscle: float = 0.05) -> Tensor:
    """Whether each body is viable.

    Args:
        material: [B, X, Y, Z] int, material codes.
        min_filled: fraction of the grid's cells that must hold a voxel.
        min_muscle: fraction of the grid's cells that must be muscle.

    Returns:
        [B] bool.
    """
    if material.dim() != 4:
        raise ValueError(f"material: expected shape [B, X, Y, Z], got {list(material.shape)}")
    cells = material[0].numel() if material.shape[0] else 0
    need_filled = math.ceil(min_filled * cells)
    need_muscle = math.ceil(min_muscle * cells)
    flat = material.flatten(1)
    filled = (flat > 0).sum(1)
    muscle = (flat == MUSCLE).sum(1)
    return (filled >= need_filled) & (muscle >= need_muscle)


def viability_counts(material: Tensor) -> tuple[Tensor, Tensor]:
    """[B, X, Y, Z] -> ([B] filled cells, [B] muscle cells), int64."""
    flat = material.flatten(1)
    return (flat > 0).sum(1), (flat == MUSCLE).sum(1)


