"""What a run carries from generation to generation, and what its checkpoint holds.

A run's state is its population, its trials' random streams and its fitness curves (one
best and one median point per generation, from which a resumed run rebuilds its
recordings). :meth:`RunState.start` makes generation 0; :meth:`RunState.resume` takes
the state back from a checkpoint, and :meth:`RunState.checkpoint` is what one holds.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import torch

from torchsoft.evolution.population import Population
from torchsoft.evolution.step import Evaluator, GenerationRecord, Rules, initial_population
from torchsoft.evolution.streams import TrialStreams


@dataclasses.dataclass
class RunState:
    """A run between two generations.

    Fields:
        pop: the population (its generation is the run's).
        streams: the trials' random streams.
        best_curve, median_curve: per generation so far, [T] best and median fitness of
            the valid survivors.
        resumed_from: the generation this launch started from (-1: generation 0 here).
    """

    pop: Population
    streams: TrialStreams
    best_curve: list[np.ndarray]
    median_curve: list[np.ndarray]
    resumed_from: int

    @classmethod
    def start(cls, seeds: tuple[int, ...], rules: Rules, evaluate: Evaluator
              ) -> tuple[RunState, GenerationRecord]:
        """Generation 0, made and evaluated, and its record."""
        streams = TrialStreams.from_seeds(seeds)
        pop, record = initial_population(streams, rules, evaluate)
        b, m = curve_point(pop)
        return cls(pop, streams, [b], [m], -1), record

    @classmethod
    def resume(cls, seeds: tuple[int, ...], ckpt: dict) -> RunState:
        """The state a checkpoint holds."""
        streams = TrialStreams.from_seeds(seeds)
        streams.load_state_dict(ckpt["streams"])
        pop = Population.from_state_dict(ckpt["population"])
        return cls(pop, streams, list(ckpt["best"].numpy()), list(ckpt["median"].numpy()),
                   pop.generation)

    def advanced(self, pop: Population) -> None:
        """Take the population of the next generation and its curves' points."""
        self.pop = pop
        b, m = curve_point(pop)
        self.best_curve.append(b)
        self.median_curve.append(m)

    def checkpoint(self, identity: dict, code: str, history_parts: int,
                   recording: dict | None) -> dict:
        """The checkpoint of this state (evolution.checkpoint.save_checkpoint writes it)."""
        return {
            "identity": json.dumps(identity, default=list), "generation": self.pop.generation,
            "physics_code": code,
            "population": self.pop.state_dict(), "streams": self.streams.state_dict(),
            "history_parts": history_parts,
            "best": torch.from_numpy(np.stack(self.best_curve)),
            "median": torch.from_numpy(np.stack(self.median_curve)),
            "recording": recording,
        }


def curve_point(pop: Population) -> tuple[np.ndarray, np.ndarray]:
    """[T] best and median fitness of the valid survivors (NaN where none is valid)."""
    f = torch.where(pop.valid, pop.fitness, torch.full_like(pop.fitness, torch.nan))
    f = f.cpu().numpy()
    with np.errstate(all="ignore"):
        empty = np.isnan(f).all(axis=1)
        filled = np.where(empty[:, None], 0.0, f)
        best = np.where(empty, np.nan, np.nanmax(filled, axis=1))
        median = np.where(empty, np.nan, np.nanmedian(filled, axis=1))
    return best, median


