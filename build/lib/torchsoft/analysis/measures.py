"""Per-trial measures of Cheney et al. (2018) that read one trial's history.

Each function takes one trial's rows (a :class:`~torchsoft.analysis.history.History`
slice sorted by generation, as ``History.trial_slices`` yields) and works on whole
columns with NumPy; none loops over rows.

- best fitness per generation: the maximum over that generation's rows. The rows are
  parents and children, and every treatment keeps the fittest of them (truncation keeps
  it; in age-fitness Pareto selection nothing dominates it), so this is also the best
  survivor's fitness.
- best-so-far turnover: how many distinct morphologies hold the best-so-far at some
  point. The best-so-far changes hands only on a strict improvement; inside a
  generation a tie goes to the older individual (smaller id). Each morphology counts
  from the generation it first takes the best-so-far, so the turnover up to any
  generation g is that of the history cut at g.
- age-zero points: (generation, fitness) of every row with age 0 and finite fitness;
  :func:`age_zero_groups` reduces them to each generation's count, mean and sum of
  squared deviations, which is all a linear regression on them needs.
- morphological age: generations since an individual's body was made, by a body
  mutation or in the initial population (controller children keep their parent's body).
"""

from __future__ import annotations

import numpy as np

from torchsoft.analysis.history import CONTROL, History


def generation_starts(generation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct generations of a sorted column and where each starts.

    Args:
        generation: [R] int, sorted ascending.

    Returns:
        ([G] generations, [G] start index of each in ``generation``).
    """
    gens, starts = np.unique(generation, return_index=True)
    return gens, starts


def best_per_generation(h: History) -> tuple[np.ndarray, np.ndarray]:
    """The best fitness of each generation of one trial.

    Returns:
        ([G] generations, [G] best fitness; -inf where every row diverged).
    """
    gens, starts = generation_starts(h.generation)
    return gens, np.maximum.reduceat(h.fitness, starts)


def best_rows(h: History) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The row of each generation's best individual: the fittest, and among ties the
    oldest (smallest id).

    Returns:
        ([G] generations, [G] best fitness, [G] row index into ``h`` of its holder).
    """
    gens, starts = generation_starts(h.generation)
    best = np.maximum.reduceat(h.fitness, starts)  # [G]
    gidx = _generation_index(starts, len(h.fitness))
    cand = np.flatnonzero(h.fitness == best[gidx])
    order = np.lexsort((h.id[cand], gidx[cand]))
    cand = cand[order]
    first = np.unique(gidx[cand], return_index=True)[1]
    return gens, best, cand[first]


def best_so_far_holders(h: History) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The individuals that take over the best-so-far, in order.

    Returns:
        ([K] generation of each takeover, [K] id of the new holder, [K] its morph_id).
    """
    gens, best, holder = best_rows(h)
    previous = np.maximum.accumulate(np.concatenate(([-np.inf], best[:-1])))
    taken = (best > previous) & np.isfinite(best)  # [G] strict improvement
    rows = holder[taken]
    return gens[taken], h.id[rows], h.morph_id[rows]


def turnover_generations(h: History) -> np.ndarray:
    """The generation at which each distinct best-so-far morphology first takes it:
    [M] int, ascending."""
    gens, _, morphs = best_so_far_holders(h)
    first = np.unique(morphs, return_index=True)[1]
    return np.sort(gens[first]).astype(np.int64)


def best_so_far_turnover(h: History) -> int:
    """The number of distinct morphologies that hold the best-so-far at some point."""
    return int(len(turnover_generations(h)))


def age_zero_points(h: History) -> tuple[np.ndarray, np.ndarray]:
    """(generation, fitness) of the rows with age 0 and finite fitness: [A], [A]."""
    mask = (h.age == 0) & np.isfinite(h.fitness)
    return h.generation[mask], h.fitness[mask]


def age_zero_groups(h: History) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The age-zero points of each generation, reduced to what a regression needs.

    Returns:
        ([G] generations, [G] int64 count n, [G] mean fitness, [G] sum of squared
        deviations from that mean); the mean and the sum are NaN where n is 0.
    """
    gens, starts = generation_starts(h.generation)
    gidx = _generation_index(starts, len(h.fitness))
    mask = (h.age == 0) & np.isfinite(h.fitness)
    g, f = gidx[mask], h.fitness[mask]
    n = np.bincount(g, minlength=len(gens)).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(g, weights=f, minlength=len(gens)) / n
    m2 = np.bincount(g, weights=(f - mean[g]) ** 2, minlength=len(gens))
    m2[n == 0] = np.nan
    return gens, n, mean, m2


def morphological_age(h: History) -> np.ndarray:
    """[R] int64, each row's generation minus the birth generation of its body.

    The body's birth is that of the row's nearest ancestor-or-self that is not a
    controller child (a body child or an initial individual; a parent missing from the
    history also ends the walk), read from its first row.
    """
    ids, first = np.unique(h.id, return_index=True)  # [I]; rows are by generation
    n = len(ids)
    parent = np.minimum(np.searchsorted(ids, h.parent_id[first]), max(n - 1, 0))  # [I]
    known = ids[parent] == h.parent_id[first]
    up = np.where(known & (h.mutation[first] == CONTROL), parent, np.arange(n))  # [I]
    for _ in range(n.bit_length() + 1):  # pointer jumping: log2(depth) passes
        if np.array_equal(up[up], up):
            break
        up = up[up]
    else:
        raise ValueError("morphological_age: the history's parent_id links form a cycle")
    born = h.generation[first].astype(np.int64)  # [I] birth generation of each individual
    return h.generation.astype(np.int64) - born[up][np.searchsorted(ids, h.id)]


def _generation_index(starts: np.ndarray, rows: int) -> np.ndarray:
    """[R] the index of each row's generation, from the generations' starts."""
    counts = np.diff(np.append(starts, rows))
    return np.repeat(np.arange(len(starts)), counts)
