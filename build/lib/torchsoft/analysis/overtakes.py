"""Lineage overtakes (Cheney et al. 2018, "morphological innovation protection"; README "Analysis").

A **morphological overtake**: a body child c of parent p is born below p; c's body is
then readapted by controller mutations, and at some generation the best of c's side
beats the best of p's side.

- c's *side* is c and every descendant reached from c through controller mutations only
  (the same body, new controllers); p's side is p and every descendant reached from p
  through controller mutations only. The two sides never share an individual.
- c is *born below* p when fitness(c) < fitness(p), strictly. Fitness is measured once,
  at evaluation, and individuals keep it, so it is read from each one's first row. A tie
  is not below; a parent that diverged or was non-viable (-inf) has nothing below it;
  a child that diverged or was non-viable (-inf) is below any viable parent, and counts
  if its side later leads.
- A side's *living members* at generation g are its individuals with a row at g (they
  took part in selection at g) and finite fitness: a diverged or non-viable robot is
  neither a side's best nor enough to keep a side alive.
- c overtakes when, at some generation where both sides have a living member, the best
  living member of c's side is strictly fitter than the best living member of p's side.
  Each child counts at most once, at the first such generation. A child born fitter than
  its parent, or a later individual that only happens to share c's shape, is none.

A **controller overtake** is the same with the roles swapped: a controller child, and
sides reached through body mutations only.

Vectorised per trial (no loop over individuals or generations). The parent links of one
kind of mutation form a forest whose roots are the initial individuals and the children
of the other kind; c's side is the whole tree rooted at c, and p's side the subtree
below p. Each row is labelled with its tree's root (pointer jumping); the best living
member per (tree, generation) is one sorted segment maximum; p's side at g is the rows
of p's tree at g that descend from p, tested by lifting each to p's depth (binary
lifting over the same pointer-jumping tables). Each generation of c's tree is compared
once, and only with the rows of p's tree alive at that generation: the work is bounded
by the pairs of rows alive in one generation, not by candidates x generations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torchsoft.analysis.history import BODY, CONTROL, History


@dataclass(frozen=True, slots=True)
class Overtakes:
    """The overtaking children of one trial, sorted by child id; K of them.

    Fields:
        parent: [K] int64, the id of each child's parent p.
        child: [K] int64, the id of the child c.
        generation: [K] int64, the first generation at which c's side leads p's side.
    """

    parent: np.ndarray
    child: np.ndarray
    generation: np.ndarray

    def __len__(self) -> int:
        return len(self.child)


def morphological_overtakes(h: History) -> Overtakes:
    """Body children born below their parent whose controller-readapted side passes the
    parent's (one trial's rows, sorted by generation)."""
    return lineage_overtakes(h, child_kind=BODY, side_kind=CONTROL)


def controller_overtakes(h: History) -> Overtakes:
    """Controller children born below their parent whose side, reached through body
    mutations only, passes the parent's."""
    return lineage_overtakes(h, child_kind=CONTROL, side_kind=BODY)


def lineage_overtakes(h: History, *, child_kind: int, side_kind: int) -> Overtakes:
    """The overtakes of children made by ``child_kind`` mutations, with sides reached
    through ``side_kind`` mutations only (see the module docstring).

    Args:
        h: one trial's rows, sorted by generation (``History.trial_slices``).
        child_kind, side_kind: BODY or CONTROL, different.
    """
    if {child_kind, side_kind} != {BODY, CONTROL}:
        raise ValueError(f"overtakes: child_kind and side_kind must be BODY ({BODY}) and "
                         f"CONTROL ({CONTROL}) in some order, got {child_kind}, {side_kind}")
    rows = np.flatnonzero(np.isfinite(h.fitness))  # [L] the living rows
    if len(rows) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Overtakes(empty, empty, empty.copy())
    ids, first = np.unique(h.id, return_index=True)  # [I]; rows are by generation
    n = len(ids)
    kind = h.mutation[first]  # [I]
    fitness = h.fitness[first]  # [I], kept for life
    parent = np.minimum(np.searchsorted(ids, h.parent_id[first]), n - 1)  # [I]
    known = ids[parent] == h.parent_id[first]
    self_ = np.arange(n)
    up = np.where(known & (kind == side_kind), parent, self_)  # [I] side edge, or a root
    jumps, depth = _pointer_jumping(up)
    root = jumps[-1]  # [I] the root of each individual's tree
    candidate = known & (kind == child_kind) & (fitness < fitness[parent])  # roots all

    # Living rows, grouped by (tree, generation): [U] groups, each a slice of `rows`.
    who = np.searchsorted(ids, h.id[rows])  # [L] individual of each living row
    g_min = int(h.generation.min())
    span = np.int64(int(h.generation.max()) - g_min + 1)
    key = root[who].astype(np.int64) * span + (h.generation[rows] - g_min)  # [L]
    order = np.argsort(key, kind="stable")
    key, rows, who = key[order], rows[order], who[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    ends = np.r_[starts[1:], len(key)]
    group_key = key[starts]  # [U] sorted
    group_tree = group_key // span
    best = np.maximum.reduceat(h.fitness[rows], starts)  # [U]

    # c's side at g is its whole tree: one group. p's side is p's tree's group at g,
    # narrowed to p's descendants.
    q = np.flatnonzero(candidate[group_tree])  # [Q] groups of candidate trees
    c = group_tree[q]
    p = parent[c]
    want = root[p].astype(np.int64) * span + group_key[q] % span
    at = np.minimum(np.searchsorted(group_key, want), len(group_key) - 1)
    there = group_key[at] == want
    q, c, p, at = q[there], c[there], p[there], at[there]
    size = ends[at] - starts[at]  # [Q] rows of p's tree alive at g, each >= 1
    head = np.cumsum(size) - size  # [Q] where each query's pairs start
    pair = np.repeat(np.arange(len(q)), size)  # [M] the query of each (query, row) pair
    slot = starts[at][pair] + np.arange(len(pair)) - head[pair]  # [M] its row in `rows`
    member = who[slot]  # [M] an individual of p's tree alive at g
    steps = depth[member] - depth[p[pair]]
    in_p_side = (steps >= 0) & (_lift(member, np.maximum(steps, 0), jumps) == p[pair])
    f = np.where(in_p_side, h.fitness[rows[slot]], -np.inf)  # [M]
    p_best = np.maximum.reduceat(f, head) if len(q) else np.zeros(0)  # [Q]
    leads = np.isfinite(p_best) & (best[q] > p_best)  # [Q]

    # The first leading generation of each child: groups are sorted by (tree, generation).
    c, first_lead = np.unique(c[leads], return_index=True)
    generation = (group_key[q[leads]][first_lead] % span + g_min).astype(np.int64)
    return Overtakes(ids[parent[c]], ids[c], generation)


def _pointer_jumping(up: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Ancestor tables of a forest given as parent pointers (a root points to itself).

    Args:
        up: [I] int, each node's parent, or the node itself at a root.

    Returns:
        (jumps, depth): jumps[k] [I] is each node's 2^k-th ancestor (its root if the
        path is shorter), and jumps[-1] is its root; depth [I] its distance to the root.

    Raises ValueError when the pointers form a cycle (no history can).
    """
    ptr = up
    depth = (up != np.arange(len(up))).astype(np.int64)
    jumps = [ptr]
    for _ in range(len(up).bit_length() + 1):  # a path of length d takes log2(d) passes
        if np.array_equal(up[ptr], ptr):  # every pointer is at a root
            return jumps, depth
        depth = depth + depth[ptr]
        ptr = ptr[ptr]
        jumps.append(ptr)
    raise ValueError("overtakes: the history's parent_id links form a cycle")


def _lift(node: np.ndarray, steps: np.ndarray, jumps: list[np.ndarray]) -> np.ndarray:
    """Each node's ancestor ``steps`` edges up ([M] each); steps <= its depth."""
    for k, up in enumerate(jumps):
        move = ((steps >> k) & 1).astype(bool)
        node = np.where(move, up[node], node)
    return node
