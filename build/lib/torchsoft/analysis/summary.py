"""Summaries of trials and treatments: the one pass over the histories that analysis makes.

Each run directory is read once (only the needed columns), split into trials, and each
trial reduced to a :class:`TrialSummary`; the run's rows are then dropped, so memory is
bounded by the largest run directory, not by the whole experiment. Trials are grouped by
treatment into a :class:`TreatmentSummary`, whose arrays the statistics, tables and
figures read.

Every measure is kept per trial and generation: the best fitness and the best
individual's ages; the counted measures (best-so-far turnover, morphological and
controller overtakes) as counts up to and including each generation, so a treatment's
count "at generation g" is that of its histories cut at g; and the age-zero points as
per-generation groups (count, mean, sum of squared deviations), enough for the age-0
regression up to any generation. These [T, G] arrays are all the tables and the fitness
figure read, so :mod:`torchsoft.analysis.generations` can store them as one compact CSV
and rebuild the same summaries from it.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torchsoft.analysis.history import History, read_history
from torchsoft.analysis.measures import (
    age_zero_groups,
    best_rows,
    morphological_age,
    turnover_generations,
)
from torchsoft.analysis.overtakes import controller_overtakes, morphological_overtakes
from torchsoft.analysis.runs import RunInfo, Treatment
from torchsoft.analysis.statistics import Trend, grouped_linear_trend

# Counted measures: cumulative counts per trial and generation.
COUNTED = ("turnover", "morph_overtakes", "controller_overtakes")
# Every per-generation field of a TrialSummary, stacked to [T, G] in a TreatmentSummary.
PER_GENERATION = ("best", "best_age", "best_morph_age", *COUNTED,
                  "age0_n", "age0_mean", "age0_m2")


@dataclass(frozen=True, slots=True)
class TrialSummary:
    """One trial reduced to the paper's measures, per generation it recorded.

    Fields:
        seed: the trial's seed.
        generations: [G] int64, ascending.
        best: [G] float64, the best fitness of each generation (-inf if all diverged).
        best_age: [G] float64, the recorded age of that generation's best individual
            (the fittest, a tie to the smallest id); NaN where the best is -inf.
        best_morph_age: [G] float64, its morphological age (generations since its body
            was made, :func:`~torchsoft.analysis.measures.morphological_age`); NaN likewise.
        turnover: [G] int64, distinct best-so-far morphologies up to each generation.
        morph_overtakes: [G] int64, body children whose controller-readapted side has
            led their parent's by each generation (lineage overtakes, README "Analysis").
        controller_overtakes: [G] int64, the same for controller children.
        age0_n: [G] int64, rows of age 0 with finite fitness in each generation.
        age0_mean: [G] float64, their mean fitness (NaN where age0_n is 0).
        age0_m2: [G] float64, their sum of squared deviations from it (NaN likewise).
    """

    seed: int
    generations: np.ndarray
    best: np.ndarray
    best_age: np.ndarray
    best_morph_age: np.ndarray
    turnover: np.ndarray
    morph_overtakes: np.ndarray
    controller_overtakes: np.ndarray
    age0_n: np.ndarray
    age0_mean: np.ndarray
    age0_m2: np.ndarray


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
        best_age, best_morph_age: [T, G] float, the ages of each generation's best.
        turnover, morph_overtakes, controller_overtakes: [T, G] int, each trial's count
            up to and including each generation.
        age0_n, age0_mean, age0_m2: [T, G], each trial's age-zero groups.
        (All as in :class:`TrialSummary`.)
        run_dirs: the run directories the trials came from (none when read from CSV).
        waterfall: the rows of the waterfall trial, if it belongs to this treatment.
    """

    treatment: Treatment
    seeds: np.ndarray
    generations: np.ndarray
    best: np.ndarray
    best_age: np.ndarray
    best_morph_age: np.ndarray
    turnover: np.ndarray
    morph_overtakes: np.ndarray
    controller_overtakes: np.ndarray
    age0_n: np.ndarray
    age0_mean: np.ndarray
    age0_m2: np.ndarray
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

    def age_zero_trend(self, generation: int) -> Trend:
        """The linear trend of age-zero fitness against generation, over every trial's
        age-zero rows of generations 0 to ``generation``."""
        keep = self.generations <= self.resolve(generation)  # [G]
        x = np.broadcast_to(self.generations[keep], self.age0_n[:, keep].shape)  # [T, G']
        return grouped_linear_trend(x.ravel(), self.age0_n[:, keep].ravel(),
                                    self.age0_mean[:, keep].ravel(),
                                    self.age0_m2[:, keep].ravel())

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
    gens, best, holder = best_rows(h)
    gens = gens.astype(np.int64)
    none = ~np.isfinite(best)  # every row diverged: no best individual
    best_age = np.where(none, np.nan, h.age[holder])
    best_morph_age = np.where(none, np.nan, morphological_age(h)[holder])
    _, n, mean, m2 = age_zero_groups(h)

    def upto(events: np.ndarray) -> np.ndarray:  # [G] events at or before each generation
        return np.searchsorted(np.sort(events), gens, side="right").astype(np.int64)

    return TrialSummary(
        seed=seed,
        generations=gens,
        best=best,
        best_age=best_age.astype(np.float64),
        best_morph_age=best_morph_age.astype(np.float64),
        turnover=upto(turnover_generations(h)),
        morph_overtakes=upto(morphological_overtakes(h).generation),
        controller_overtakes=upto(controller_overtakes(h).generation),
        age0_n=n,
        age0_mean=mean,
        age0_m2=m2,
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
        t: combine_trials(t, trials[t], tuple(dirs[t]), falls.get(t)) for t in sorted(trials)
    }


def combine_trials(
    treatment: Treatment,
    trials: dict[int, TrialSummary],
    run_dirs: tuple[Path, ...] = (),
    waterfall: Waterfall | None = None,
) -> TreatmentSummary:
    """The :class:`TreatmentSummary` of ``{seed: trial}``, on the generations all share."""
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
    at = [np.searchsorted(s.generations, common) for s in summaries]
    return TreatmentSummary(
        treatment=treatment,
        seeds=seeds,
        generations=common,
        **{name: np.stack([getattr(s, name)[i] for s, i in zip(summaries, at, strict=True)])
           for name in PER_GENERATION},  # each [T, G]
        run_dirs=run_dirs,
        waterfall=waterfall,
    )
