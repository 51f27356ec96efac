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
- age-zero points: (generation, fitness) of every row with age 0 and finite fitness.
"""

from __future__ import annotations

import numpy as np

from torchsoft.analysis.history import History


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


def best_so_far_holders(h: History) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The individuals that take over the best-so-far, in order.

    Returns:
        ([K] generation of each takeover, [K] id of the new holder, [K] its morph_id).
    """
    gens, starts = generation_starts(h.generation)
    best = np.maximum.reduceat(h.fitness, starts)  # [G]
    counts = np.diff(np.append(starts, len(h.fitness)))
    gidx = np.repeat(np.arange(len(gens)), counts)  # [R] generation index of each row
    cand = np.flatnonzero(h.fitness == best[gidx])
    # Among the rows that reach their generation's best, the oldest (smallest id) holds it.
    order = np.lexsort((h.id[cand], gidx[cand]))
    cand = cand[order]
    first = np.unique(gidx[cand], return_index=True)[1]
    holder = cand[first]  # [G] row index of each generation's best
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
