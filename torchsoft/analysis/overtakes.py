"""Overtakes (SPEC section 5; Cheney et al. 2018, "morphological innovation protection").

A **morphological overtake**: a body mutation turns morphology P into C, and C starts
below P; later, while both are in the population, the best fitness among individuals
of morphology C exceeds that among individuals of P. It counts once per (P, C) pair.

Precisely, with M_X(g) the best fitness among generation g's rows (the parents and
children that took part in selection at g) whose group is X:

- a *birth* is the first row of an individual (its first generation g0);
- C starts below P when M_C(g0) < M_P(g0) (both groups present at g0);
- the pair (P, C) overtakes when M_C(g) > M_P(g) for some g > g0 with both present.

Among the births of one pair that start below, the earliest decides: a later one only
looks at a subset of the same generations.

A **controller overtake** is the same with controller lineages in place of
morphologies. A morphology is what a body mutation changes and a controller mutation
keeps; symmetrically, an individual's *controller lineage* is the id of its nearest
ancestor-or-self made by a controller mutation (or by initialisation). It passes
unchanged through body mutations, so lineage C holds exactly the individuals that
carry the controller that C's controller mutation made, on whatever body. Controller
births are the first rows of controller-mutation children, P their parent's lineage.

Everything is vectorised per trial: group maxima by sorting (group, generation) keys,
and the later generations of every pair by one expanded index array.
"""

from __future__ import annotations

import numpy as np

from torchsoft.analysis.history import BODY, CONTROL, History


def find_overtakes(
    generation: np.ndarray,
    group: np.ndarray,
    fitness: np.ndarray,
    birth_generation: np.ndarray,
    parent_group: np.ndarray,
    child_group: np.ndarray,
) -> np.ndarray:
    """The (P, C) pairs that overtake, for one trial.

    Args:
        generation: [R] int, the generation of each row.
        group: [R] int64, each row's group (morph_id, or controller lineage).
        fitness: [R] float, -inf for diverged.
        birth_generation: [E] int, the generation g0 of each birth event.
        parent_group: [E] int64, P of each birth.
        child_group: [E] int64, C of each birth.

    Returns:
        [K, 2] int64, the distinct overtaking (P, C) pairs, sorted.
    """
    empty = np.zeros((0, 2), dtype=np.int64)
    if len(birth_generation) == 0 or len(generation) == 0:
        return empty
    groups, gi = np.unique(group, return_inverse=True)
    g_min = int(generation.min())
    span = int(generation.max()) - g_min + 1
    keys = gi.astype(np.int64) * span + (generation.astype(np.int64) - g_min)  # [R]
    order = np.argsort(keys, kind="stable")
    keys = keys[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    k = keys[starts]  # [U] sorted distinct (group, generation) keys
    best = np.maximum.reduceat(fitness[order], starts)  # [U] M_X(g)

    def lookup(grp_index: np.ndarray, gen_offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        want = grp_index * span + gen_offset
        pos = np.minimum(np.searchsorted(k, want), len(k) - 1)
        return pos, k[pos] == want

    p_idx = np.searchsorted(groups, parent_group)
    c_idx = np.searchsorted(groups, child_group)
    known = (p_idx < len(groups)) & (c_idx < len(groups))
    p_idx, c_idx = np.minimum(p_idx, len(groups) - 1), np.minimum(c_idx, len(groups) - 1)
    known &= (groups[p_idx] == parent_group) & (groups[c_idx] == child_group)
    known &= p_idx != c_idx
    g0 = birth_generation.astype(np.int64) - g_min
    pp, p_there = lookup(p_idx, g0)
    cp, c_there = lookup(c_idx, g0)
    below = known & p_there & c_there & (best[cp] < best[pp])
    if not below.any():
        return empty
    p_idx, c_idx, g0 = p_idx[below], c_idx[below], g0[below]
    # One event per pair: the earliest birth that starts below.
    pair_order = np.lexsort((g0, c_idx, p_idx))
    p_idx, c_idx, g0 = p_idx[pair_order], c_idx[pair_order], g0[pair_order]
    first = np.r_[True, (p_idx[1:] != p_idx[:-1]) | (c_idx[1:] != c_idx[:-1])]
    p_idx, c_idx, g0 = p_idx[first], c_idx[first], g0[first]
    # Every later generation in which C is present, pair by pair, as one flat index.
    lo = np.searchsorted(k, c_idx * span + g0 + 1)
    hi = np.searchsorted(k, (c_idx + 1) * span)
    length = hi - lo  # [Q]
    pair = np.repeat(np.arange(len(lo)), length)  # [L]
    offsets = np.arange(len(pair)) - np.repeat(np.cumsum(length) - length, length)
    at = lo[pair] + offsets  # [L] positions of (C, g) in k
    gen_offset = k[at] - c_idx[pair] * span
    pos, p_there = lookup(p_idx[pair], gen_offset)
    over = p_there & (best[at] > best[pos])
    hit = np.bincount(pair[over], minlength=len(lo)) > 0
    return np.stack([groups[p_idx[hit]], groups[c_idx[hit]]], axis=1)


def _births(h: History) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first row of each individual: (ids [I], first row [I], parent row [I], ok [I])."""
    ids, first = np.unique(h.id, return_index=True)  # first occurrence: rows are by generation
    parent = h.parent_id[first]
    pos = np.minimum(np.searchsorted(ids, parent), len(ids) - 1)
    ok = ids[pos] == parent
    return ids, first, first[pos], ok


def morphological_overtakes(h: History) -> np.ndarray:
    """The (P, C) morphology pairs of one trial that overtake: [K, 2] morph_ids."""
    _, first, parent_row, ok = _births(h)
    body = ok & (h.mutation[first] == BODY)
    return find_overtakes(
        h.generation,
        h.morph_id,
        h.fitness,
        h.generation[first[body]],
        h.morph_id[parent_row[body]],
        h.morph_id[first[body]],
    )


def controller_lineage(h: History, births=None) -> np.ndarray:
    """Each row's controller lineage: the id of its nearest controller-mutation (or
    initial, or parentless) ancestor-or-self. Returns [R] int64."""
    ids, first, _, ok = _births(h) if births is None else births
    parent = np.searchsorted(ids, h.parent_id[first])
    root = ~ok | (h.mutation[first] != BODY)
    label = np.where(root, np.arange(len(ids)), np.minimum(parent, len(ids) - 1))
    while True:  # pointer jumping: log2(depth) passes
        nxt = label[label]
        if np.array_equal(nxt, label):
            break
        label = nxt
    return ids[label][np.searchsorted(ids, h.id)]


def controller_overtakes(h: History) -> np.ndarray:
    """The (P, C) controller-lineage pairs of one trial that overtake: [K, 2] ids."""
    births = _births(h)
    ids, first, parent_row, ok = births
    lineage = controller_lineage(h, births)
    ctrl = ok & (h.mutation[first] == CONTROL)
    return find_overtakes(
        h.generation,
        lineage,
        h.fitness,
        h.generation[first[ctrl]],
        lineage[parent_row[ctrl]],
        lineage[first[ctrl]],
    )
