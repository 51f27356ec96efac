"""Hand-made trial histories with known answers, the plain-loop reference of the lineage
overtakes that the vectorised count must equal, and a brute-force rank-sum p."""

from __future__ import annotations

import itertools
import math
from collections import defaultdict

import numpy as np

from torchsoft.analysis.history import MUTATIONS, History
from torchsoft.analysis.overtakes import Overtakes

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


def life(i: int, parent: int, kind: str, fitness: float, gens, morph: int = A) -> list[Row]:
    """Rows of individual ``i`` for each generation it lives (age is not read)."""
    return [(g, i, parent, morph, kind, 0, fitness) for g in gens]


def found(o: Overtakes) -> list[tuple[int, int, int]]:
    return list(zip(o.parent.tolist(), o.child.tolist(), o.generation.tolist(), strict=True))


def cross_rows() -> list[Row]:
    """x (A, 5) makes c1 (B, 3) and y (B, 8) makes c2 (A, 4); both readapt and pass."""
    return (life(0, -1, "init", 5.0, range(5), morph=A)
            + life(1, -1, "init", 8.0, range(5), morph=B)
            + life(2, 0, "body", 3.0, range(1, 5), morph=B)
            + life(3, 2, "control", 6.0, range(2, 5), morph=B)  # c1's side leads 2..4
            + life(4, 1, "body", 4.0, range(1, 5), morph=A)
            + life(5, 4, "control", 9.0, range(3, 5), morph=A))  # c2's side leads 3..4


def reference_overtakes(h: History, child_kind: int, side_kind: int) -> list[tuple[int, int, int]]:
    """SPEC section 5 in plain loops: each candidate's two sides as sets, then every
    generation in order."""
    first: dict[int, int] = {}
    for row, i in enumerate(h.id.tolist()):
        first.setdefault(i, row)
    kind = {i: int(h.mutation[r]) for i, r in first.items()}
    fitness = {i: float(h.fitness[r]) for i, r in first.items()}
    parent = {i: int(h.parent_id[r]) for i, r in first.items()}
    children = defaultdict(list)
    for i in first:
        children[parent[i]].append(i)

    def side(i: int) -> set[int]:
        out, todo = set(), [i]
        while todo:
            x = todo.pop()
            out.add(x)
            todo += [y for y in children[x] if kind[y] == side_kind]
        return out

    living = defaultdict(list)  # generation -> [(id, fitness)]
    for g, i, f in zip(h.generation.tolist(), h.id.tolist(), h.fitness.tolist(), strict=True):
        if math.isfinite(f):
            living[g].append((i, f))
    out = []
    for c in sorted(first):
        p = parent[c]
        if kind[c] != child_kind or p not in first or not fitness[c] < fitness[p]:
            continue
        mine, theirs = side(c), side(p)
        for g in sorted(living):
            a = [f for i, f in living[g] if i in mine]
            b = [f for i, f in living[g] if i in theirs]
            if a and b and max(a) > max(b):
                out.append((p, c, g))
                break
    return out


def reference_rank_sum_p(x, y) -> float:
    """The reference p of torchsoft's rank-sum test: for at most 8 values a side, the
    two-sided exact p of the Mann-Whitney U over every split of the pooled values into
    samples of the same sizes (ties count a half), 2 min(P(U >= u), P(U <= u)) capped at
    1; above that, scipy's normal approximation (ranksums)."""
    from scipy import stats

    x = [v for v in np.asarray(x, dtype=float) if np.isfinite(v)]
    y = [v for v in np.asarray(y, dtype=float) if np.isfinite(v)]
    if max(len(x), len(y)) > 8:
        return float(stats.ranksums(x, y).pvalue)
    both = x + y

    def u(idx):
        rest = [both[j] for j in range(len(both)) if j not in idx]
        return sum((both[i] > b) + 0.5 * (both[i] == b) for i in idx for b in rest)

    observed = u(set(range(len(x))))
    splits = [u(set(c)) for c in itertools.combinations(range(len(both)), len(x))]
    ge = sum(s >= observed - 1e-9 for s in splits) / len(splits)
    le = sum(s <= observed + 1e-9 for s in splits) / len(splits)
    return min(1.0, 2 * min(ge, le))
