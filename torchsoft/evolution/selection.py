"""Age-fitness Pareto selection (Schmidt & Lipson 2011; Cheney et al. 2018; docs/design.md).

Individual j dominates individual i when it is at least as fit and at least as young,
``f_j >= f_i and a_j <= a_i``. In an exact tie (equal fitness and equal age) the newer
individual (larger id) dominates the older, so that a stale lineage cannot hold a slot
against an identical newcomer. An individual's rank is the number of individuals that
dominate it; rank 0 is the Pareto front.

Survivors fill by whole ranks. Inside the rank that overflows we keep the fitter ones,
then the younger, then the newer (a deterministic total order). The original code used
a log-rank roulette there; a deterministic order keeps runs reproducible and bit-identical
on resume, and it never drops the fittest individual.

Invalid individuals (diverged, non-viable, non-finite fitness) rank after every valid one.
With ``use_age=False`` every age is equal, and selection becomes (P+P) truncation on
fitness, ties going to the newer individual.

Everything is vectorised over trials: a [T, M, M] domination matrix, no Python loops over
individuals.
"""

from __future__ import annotations

import torch

from torchsoft.types import Tensor


def dominates(fitness: Tensor, age: Tensor, ids: Tensor) -> Tensor:
    """Domination matrix: ``D[t, j, i]`` is True when j dominates i in trial t.

    Args:
        fitness: [T, M] float, finite for valid individuals.
        age: [T, M] int or float.
        ids: [T, M] int64, unique inside a trial; larger is newer.

    Returns:
        [T, M, M] bool, with a False diagonal.
    """
    fj, fi = fitness[:, :, None], fitness[:, None, :]  # [T, M, 1], [T, 1, M]
    aj, ai = age[:, :, None], age[:, None, :]
    weak = (fj >= fi) & (aj <= ai)
    tie = (fj == fi) & (aj == ai)
    newer = ids[:, :, None] > ids[:, None, :]
    return weak & (~tie | newer)  # [T, M, M]; the diagonal is a tie that is not newer


def domination_rank(fitness: Tensor, age: Tensor, ids: Tensor, valid: Tensor) -> Tensor:
    """How many valid individuals dominate each one; invalid individuals rank last.

    Args:
        fitness: [T, M] float.
        age: [T, M] int or float.
        ids: [T, M] int64, unique inside a trial.
        valid: [T, M] bool; invalid individuals get rank M (after every valid rank).

    Returns:
        [T, M] int64 rank.
    """
    m = fitness.shape[1]
    valid = valid & torch.isfinite(fitness)
    f = torch.where(valid, fitness, torch.zeros_like(fitness))
    dom = dominates(f, age, ids) & valid[:, :, None]  # only valid individuals dominate
    rank = dom.sum(dim=1)  # [T, M]
    return torch.where(valid, rank, torch.full_like(rank, m))


def selection_order(fitness: Tensor, age: Tensor, ids: Tensor, valid: Tensor) -> Tensor:
    """All individuals of each trial from best to worst.

    The order is by rank, then fitness (higher first), then age (younger first), then id
    (newer first); invalid individuals come last, newest first.

    Args:
        fitness, age, ids, valid: [T, M] as in :func:`domination_rank`.

    Returns:
        [T, M] int64 indices into the M axis.
    """
    valid = valid & torch.isfinite(fitness)
    rank = domination_rank(fitness, age, ids, valid)
    f = torch.where(valid, fitness, torch.full_like(fitness, -torch.inf))
    # Lexicographic order by successive stable sorts, least significant key first.
    order = torch.argsort(ids, dim=1, descending=True, stable=True)
    for key, descending in ((age, False), (f, True), (rank, False)):
        k = torch.gather(key, 1, order)
        order = torch.gather(order, 1, torch.argsort(k, dim=1, descending=descending,
                                                     stable=True))
    return order  # [T, M]


def select_survivors(
    fitness: Tensor, age: Tensor, ids: Tensor, valid: Tensor, *, survivors: int,
    use_age: bool | Tensor = True,
) -> Tensor:
    """Indices of the survivors of each trial, best first.

    Args:
        fitness: [T, M] float.
        age: [T, M] int.
        ids: [T, M] int64, unique inside a trial.
        valid: [T, M] bool.
        survivors: how many to keep per trial, 1 <= survivors <= M.
        use_age: False gives plain truncation on fitness (``protection=none``); a [T]
            bool tensor decides per trial.

    Returns:
        [T, survivors] int64 indices into the M axis.
    """
    m = fitness.shape[1]
    if not 1 <= survivors <= m:
        raise ValueError(f"survivors: must be in [1, {m}], got {survivors}")
    if isinstance(use_age, Tensor):
        age = torch.where(use_age.reshape(-1, 1), age, torch.zeros_like(age))
    elif not use_age:
        age = torch.zeros_like(age)
    return selection_order(fitness, age, ids, valid)[:, :survivors]
