"""Hand-made trial histories with known answers."""

from __future__ import annotations

import numpy as np

from torchsoft.analysis.history import MUTATIONS, History

# (generation, id, parent_id, morph_id, mutation, age, fitness)
Row = tuple[int, int, int, int, str, int, float]


def history(rows: list[Row], trial: int = 1) -> History:
    """A one-trial History from row tuples, sorted by generation as read_history sorts."""
    rows = sorted(rows, key=lambda r: r[0])
    col = list(zip(*rows, strict=True))
    return History(
        trial=np.full(len(rows), trial, dtype=np.int64),
        generation=np.array(col[0], dtype=np.int32),
        id=np.array(col[1], dtype=np.int64),
        parent_id=np.array(col[2], dtype=np.int64),
        morph_id=np.array(col[3], dtype=np.int64),
        mutation=np.array([MUTATIONS.index(m) for m in col[4]], dtype=np.int8),
        age=np.array(col[5], dtype=np.int32),
        fitness=np.array(col[6], dtype=np.float64),
    )


def as_dicts(rows: list[Row], trial: int = 1) -> list[dict]:
    keys = ("generation", "id", "parent_id", "morph_id", "mutation", "age", "fitness")
    return [dict(zip(keys, r, strict=True), trial=trial) for r in rows]


A, B, C, D = 100, 200, 300, 400


def overtake_rows() -> list[Row]:
    """Individual 0 (shape A, fitness 5) makes body child 2 (shape C, 3) at generation 1;
    at generation 2 controller child 3 of 2 reaches 6 > 5, and its controller child 4 (7)
    stays ahead at 3. Individual 1 (B, 1) makes body child 5 (D, 0.5), which never passes
    it. Exactly one morphological overtake: child 2 of parent 0, at generation 2."""
    return [
        (0, 0, -1, A, "init", 0, 5.0),
        (0, 1, -1, B, "init", 0, 1.0),
        (1, 0, -1, A, "init", 1, 5.0),
        (1, 1, -1, B, "init", 1, 1.0),
        (1, 2, 0, C, "body", 0, 3.0),
        (1, 5, 1, D, "body", 0, 0.5),
        (2, 0, -1, A, "init", 2, 5.0),
        (2, 1, -1, B, "init", 2, 1.0),
        (2, 2, 0, C, "body", 1, 3.0),
        (2, 5, 1, D, "body", 1, 0.5),
        (2, 3, 2, C, "control", 1, 6.0),
        (3, 0, -1, A, "init", 3, 5.0),
        (3, 1, -1, B, "init", 3, 1.0),
        (3, 3, 2, C, "control", 2, 6.0),
        (3, 5, 1, D, "body", 2, 0.5),
        (3, 4, 3, C, "control", 2, 7.0),
    ]
