"""Summaries of trials and treatments: the one pass over the histories that analysis makes.

Each run directory is read once (only the needed columns), split into trials, and each
trial reduced to a :class:`TrialSummary`; the run's rows are then dropped, so memory is
bounded by the largest run directory, not by the whole experiment. Trials are grouped by
treatment into a :class:`TreatmentSummary`, whose arrays the statistics, tables and
figures read.

Counted measures (best-so-far turnover, morphological and controller overtakes) keep the
generation of each event, so a treatment's count "at generation g" is that of its
histories cut at g, like its best fitness at g.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torchsoft.analysis.history import History, read_history
from torchsoft.analysis.measures import age_zero_points, best_per_generation, turnover_generations
from torchsoft.analysis.overtakes import controller_overtakes, morphological_overtakes
from torchsoft.analysis.runs import RunInfo, Treatment

# Counted measures of a treatment, and the TrialSummary field of their event generations.
COUNTED = {
    "turnover": "turnover_generations",
    "morph_overtakes": "morph_overtake_generations",
    "controller_overtakes": "controller_overtake_generations",
}


@dataclass(frozen=True, slots=True)
class TrialSummary:
    """One trial reduced to the paper's measures.

    Fields:
        seed: the trial's seed.
        generations: [G] int, the generations it recorded.
        best: [G] float, the best fitness of each generation.
        turnover_generations: [M] int, the generation at which each distinct
            best-so-far morphology first held the best-so-far.
        morph_overtake_generations: [K] int, the generation at which each overtaking
            body child's side first led its parent's (lineage overtakes, README "Analysis").
        controller_overtake_generations: [K'] int, the same for controller children.
        age_zero_generation: [A] int, generation of each age-zero row.
        age_zero_fitness: [A] float, its fitness.

    All event generations are sorted ascending.
    """

    seed: int
    generations: np.ndarray
    best: np.ndarray
    turnover_generations: np.ndarray
    morph_overtake_generations: np.ndarray
    controller_overtake_generations: np.ndarray
    age_zero_generation: np.ndarray
    age_zero_fitness: np.ndarray


@dataclass(frozen=True, slots=True)
class Waterfall:
    """Every row of one trial, for the rainbow waterfall: [R] arrays."""

    seed: int
    generation: np.ndarray
    fitness: np.ndarray
    morph_id: np.ndarray
    id: np.ndarray


@dataclass(frozen=True, slots=True)
class TreatmentSummary:
    """All trials of one treatment, on their common generations.

    Fields:
        treatment: the :class:`Treatment`.
        seeds: [T] int, ascending.
        generations: [G] int, the generations every trial recorded.
        best: [T, G] float, best fitness per trial and generation.
        turnover, morph_overtakes, controller_overtakes: [T, G] int, each trial's count
            up to and including each generation (see :class:`TrialSummary`).
        age_zero_generation, age_zero_fitness: [A] pooled over trials.
        run_dirs: the run directories the trials came from.
        waterfall: the rows of the waterfall trial, if it belongs to this treatment.
    """

    treatment: Treatment
    seeds: np.ndarray
    generations: np.ndarray
    best: np.ndarray
    turnover: np.ndarray
    morph_overtakes: np.ndarray
    controller_overtakes: np.ndarray
    age_zero_generation: np.ndarray
    age_zero_fitness: np.ndarray
    run_dirs: tuple[Path, ...] = field(default=())
    waterfall: Waterfall | None = None

    def best_at(self, generation: int) -> np.ndarray:
        """[T] best fitness of each trial at ``generation`` (negative counts from the end).

        Raises ValueError when the treatment did not record that generation.
        """
        return self.best[:, self.generation_index(generation)]

    def count_at(self, measure: str, generation: int) -> np.ndarray:
        """[T] each trial's ``measure`` (turnover, morph_overtakes or
        controller_overtakes) counted over generations 0 to ``generation``."""
        if measure not in COUNTED:
            raise ValueError(f"count_at: measure must be one of {tuple(COUNTED)}, "
                             f"got {measure!r}")
        return getattr(self, measure)[:, self.generation_index(generation)]

    def age_zero_until(self, generation: int) -> tuple[np.ndarray, np.ndarray]:
        """The pooled age-zero (generation [A], fitness [A]) up to ``generation``."""
        keep = self.age_zero_generation <= self.resolve(generation)
        return self.age_zero_generation[keep], self.age_zero_fitness[keep]

    def generation_index(self, generation: int) -> int:
        g = self.resolve(generation)
        i = int(np.searchsorted(self.generations, g))
        if i >= len(self.generations) or self.generations[i] != g:
            raise ValueError(f"{self.treatment.label}: generation {generation} not recorded")
        return i

    def resolve(self, generation: int) -> int:
        """A generation number; negative ones count from the last (-1 = last)."""
        if generation < 0:
            return int(self.generations[-1]) + 1 + generation
        return int(generation)


def summarize_trial(h: History, seed: int) -> TrialSummary:
    """Reduce one trial's rows (sorted by generation) to its :class:`TrialSummary`."""
    gens, best = best_per_generation(h)
    a0_gen, a0_fit = age_zero_points(h)
    return TrialSummary(
        seed=seed,
        generations=gens,
        best=best,
        turnover_generations=turnover_generations(h),
        morph_overtake_generations=np.sort(morphological_overtakes(h).generation),
        controller_overtake_generations=np.sort(controller_overtakes(h).generation),
        age_zero_generation=a0_gen.copy(),
        age_zero_fitness=a0_fit.copy(),
    )


def summarize_runs(
    runs: Iterable[RunInfo], *, waterfall_seed: int | None = None
) -> dict[Treatment, TreatmentSummary]:
    """Read every run once and summarise its trials, grouped by treatment.

    Args:
        runs: the runs to read.
        waterfall_seed: keep all rows of this trial for the waterfall figure, in every
            treatment that has it; ``None`` keeps each treatment's smallest seed.

    Returns:
        {treatment: summary}, sorted by treatment.
    """
    trials: dict[Treatment, dict[int, TrialSummary]] = {}
    dirs: dict[Treatment, list[Path]] = {}
    falls: dict[Treatment, Waterfall] = {}
    for run in runs:
        history = read_history(run.history, protection=run.treatment.protection,
                               threshold=run.treatment.threshold) if run.mixed \
            else read_history(run.history)
        mine = trials.setdefault(run.treatment, {})
        dirs.setdefault(run.treatment, []).append(run.path)
        for seed, rows in history.trial_slices():
            if seed in mine:
                warnings.warn(
                    f"{run.treatment.label}: trial {seed} appears twice; kept the first "
                    f"(ignored the one in {str(run.path)!r})",
                    stacklevel=2,
                )
                continue
            mine[seed] = summarize_trial(rows, seed)
            old = falls.get(run.treatment)
            wanted = seed == waterfall_seed if waterfall_seed is not None else (
                old is None or seed < old.seed
            )
            if wanted:
                falls[run.treatment] = Waterfall(
                    seed, rows.generation.copy(), rows.fitness.copy(), rows.morph_id.copy(),
                    rows.id.copy(),
                )
        del history
    return {
        t: _combine(t, trials[t], tuple(dirs[t]), falls.get(t)) for t in sorted(trials)
    }


def _combine(
    treatment: Treatment,
    trials: dict[int, TrialSummary],
    run_dirs: tuple[Path, ...],
    waterfall: Waterfall | None,
) -> TreatmentSummary:
    seeds = np.array(sorted(trials), dtype=np.int64)
    summaries = [trials[int(s)] for s in seeds]
    common = summaries[0].generations
    for s in summaries[1:]:
        common = np.intersect1d(common, s.generations)
    if any(len(s.generations) != len(common) for s in summaries):
        warnings.warn(
            f"{treatment.label}: trials recorded different generations; using the "
            f"{len(common)} they share",
            stacklevel=3,
        )
    best = np.stack(
        [s.best[np.searchsorted(s.generations, common)] for s in summaries]
    )  # [T, G]
    return TreatmentSummary(
        treatment=treatment,
        seeds=seeds,
        generations=common,
        best=best,
        **{name: np.stack([np.searchsorted(getattr(s, events), common, side="right")
                           for s in summaries])
           for name, events in COUNTED.items()},  # each [T, G]
        age_zero_generation=np.concatenate([s.age_zero_generation for s in summaries]),
        age_zero_fitness=np.concatenate([s.age_zero_fitness for s in summaries]),
        run_dirs=run_dirs,
        waterfall=waterfall,
    )
