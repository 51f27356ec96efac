"""One generation of age-fitness evolution for every trial at once (docs/design.md).

``initial_population`` makes and evaluates generation 0; ``generation_step`` then

1. draws P parents per trial uniformly with replacement and mutates them into P children;
2. evaluates only the children (parents keep their measured fitness);
3. gives the children ages under the trial's protection rule, and writes their ages
   into the trial's shape table in child index order (``ages``);
4. keeps P of the 2P by age-fitness domination rank (or fitness alone for ``none``).

Each step returns the new population and a :class:`GenerationRecord` of the 2P
individuals that took part, for telemetry.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
import torch

import torchsoft as ts
from torchsoft.body import express, is_viable, morph_id
from torchsoft.evolution.ages import MorphologyTable, child_births, min_synapses_changed
from torchsoft.evolution.population import Population
from torchsoft.evolution.selection import select_survivors
from torchsoft.evolution.streams import TrialStreams
from torchsoft.genome import GenomeConfig, Genomes
from torchsoft.types import Tensor
from torchsoft.variation import KIND_INIT, init_population, mutate

# Evaluate a batch of robots: (fitness [B], diverged [B] bool).
Evaluator = Callable[[ts.Robots], tuple[Tensor, Tensor]]

MUTATION_NAMES = np.array(["init", "body", "control"])


def simulate_evaluator(sim: ts.SimConfig) -> Evaluator:
    """The physics evaluator: ``ts.simulate`` fitness, diverged robots at -inf."""

    def evaluate(robots: ts.Robots) -> tuple[Tensor, Tensor]:
        res = ts.simulate(robots, sim)  # on sim.device; the results come back to the CPU
        return res.fitness.cpu(), res.diverged.cpu()

    return evaluate


@dataclasses.dataclass(frozen=True)
class Rules:
    """The static settings of the generation loop.

    Attributes:
        protections: [T] 'none', 'morph' or 'control', per trial.
        thresholds: [T] fraction of the R**3 cells a body mutation must change to reset
            age, per trial.
        resolution: R, the voxel grid is R x R x R.
        population: P, parents per trial and children per generation.
        genome: the genome settings.
    """

    protections: tuple[str, ...]
    thresholds: tuple[float, ...]
    resolution: int
    population: int
    genome: GenomeConfig

    def __post_init__(self) -> None:
        if len(self.protections) != len(self.thresholds):
            raise ValueError(f"thresholds: {len(self.thresholds)} for "
                             f"{len(self.protections)} protections")

    @property
    def min_changed(self) -> Tensor:
        """[T] float64 threshold * R**3 per trial."""
        return torch.tensor(self.thresholds, dtype=torch.float64) * self.resolution**3

    @property
    def min_synapses(self) -> float | None:
        """The synapse entries a controller child must exceed to be reborn under control
        protection (controller 'neural'), None for the phase controller."""
        if self.genome.controller != "neural":
            return None
        return min_synapses_changed(self.resolution)

    @property
    def use_age(self) -> Tensor:
        """[T] bool: selection uses age (every protection but 'none')."""
        return torch.tensor([p != "none" for p in self.protections])


@dataclasses.dataclass(frozen=True)
class GenerationRecord:
    """The individuals that took part in one generation's selection.

    Attributes:
        generation: g (0 for the initial population).
        seeds: [T] trial seeds.
        protections, thresholds: [T] each trial's treatment.
        ids, parent_ids, morph, kind, voxels_changed, age: [T, M] int64.
        synapses_changed: [T, M] int64 synapse entries changed (controller 'neural').
        fitness: [T, M] float64.
        diverged, survived: [T, M] bool.
        evaluations: robots simulated in this generation.
        physics_seconds: wall time spent in the evaluator.
    """

    generation: int
    seeds: Tensor
    protections: tuple[str, ...]
    thresholds: tuple[float, ...]
    ids: Tensor
    parent_ids: Tensor
    morph: Tensor
    kind: Tensor
    voxels_changed: Tensor
    age: Tensor
    fitness: Tensor
    diverged: Tensor
    survived: Tensor
    evaluations: int
    physics_seconds: float
    synapses_changed: Tensor | None = None

    def columns(self) -> dict[str, np.ndarray]:
        """The history columns (README "Outputs"), one row per individual, trial-major."""
        t, m = self.ids.shape

        def flat(x: Tensor) -> np.ndarray:
            return x.detach().cpu().reshape(-1).numpy()

        return {
            "trial": np.repeat(self.seeds.cpu().numpy().astype(np.int64), m),
            "protection": np.repeat(np.array(self.protections, dtype=object), m),
            "threshold": np.repeat(np.array(self.thresholds, dtype=np.float64), m),
            "generation": np.full(t * m, self.generation, dtype=np.int64),
            "id": flat(self.ids),
            "parent_id": flat(self.parent_ids),
            "morph_id": flat(self.morph),
            "mutation": MUTATION_NAMES[flat(self.kind)],
            "voxels_changed": flat(self.voxels_changed),
            "age": flat(self.age),
            "fitness": flat(self.fitness).astype(np.float64),
            "diverged": flat(self.diverged),
            "survived": flat(self.survived),
            "synapses_changed": (np.zeros(t * m, np.int64) if self.synapses_changed is None
                                 else flat(self.synapses_changed)),
        }


def _evaluate(genomes: Genomes, rules: Rules, evaluate: Evaluator, t: int, p: int):
    """Express and evaluate genomes; returns [T, P] morph, fitness, diverged, valid, seconds."""
    robots = express(genomes, rules.resolution, rules.genome)
    viable = is_viable(robots.material, min_filled=rules.genome.min_filled,
                       min_muscle=rules.genome.min_muscle)  # [B]
    morph = morph_id(robots.material)  # [B]
    fitness = torch.full(viable.shape, -torch.inf, dtype=torch.float64, device=viable.device)
    diverged = torch.zeros_like(viable)
    start = time.perf_counter()
    idx = torch.nonzero(viable).flatten()
    if idx.numel() > 0:
        f, d = evaluate(robots[idx])
        fitness[idx] = f.to(torch.float64)
        diverged[idx] = d.to(torch.bool)
    seconds = time.perf_counter() - start
    valid = viable & ~diverged & torch.isfinite(fitness)
    fitness = torch.where(valid, fitness, torch.full_like(fitness, -torch.inf))
    shape = (t, p)
    return (morph.view(shape), fitness.view(shape), diverged.view(shape), valid.view(shape),
            int(idx.numel()), seconds)


def initial_population(
    streams: TrialStreams, rules: Rules, evaluate: Evaluator, device: torch.device | str = "cpu"
) -> tuple[Population, GenerationRecord]:
    """Generation 0: P random viable genomes per trial, all evaluated."""
    t, p = len(streams.seeds), rules.population
    genomes = init_population(list(streams.init), p, rules.resolution, rules.genome).to(device)
    morph, fitness, diverged, valid, evals, seconds = _evaluate(genomes, rules, evaluate, t, p)
    ids = torch.arange(p, device=device).expand(t, p).clone()  # [T, P]
    zeros = torch.zeros_like(ids)
    pop = Population(
        generation=0, genomes=genomes, ids=ids, parent_ids=torch.full_like(ids, -1),
        morph=morph, kind=torch.full_like(ids, KIND_INIT), voxels_changed=zeros,
        birth=zeros, fitness=fitness, diverged=diverged, valid=valid,
        table=MorphologyTable.empty(t, device).record(morph, zeros),
    )
    record = GenerationRecord(
        generation=0, seeds=torch.tensor(streams.seeds), protections=rules.protections,
        thresholds=rules.thresholds, ids=ids, parent_ids=pop.parent_ids,
        morph=morph, kind=pop.kind, voxels_changed=zeros, age=zeros, fitness=fitness,
        diverged=diverged, survived=torch.ones_like(valid), evaluations=evals,
        physics_seconds=seconds,
    )
    return pop, record


def generation_step(
    pop: Population, streams: TrialStreams, rules: Rules, evaluate: Evaluator
) -> tuple[Population, GenerationRecord]:
    """Make, evaluate, age and select one generation in every trial."""
    t, p, device = pop.trials, pop.size, pop.ids.device
    g = pop.generation + 1
    # 1. Parents, uniformly with replacement, from each trial's own stream.
    local = torch.stack([torch.randint(p, (p,), generator=gen) for gen in streams.parents])
    local = local.to(device)  # [T, P]
    offset = (torch.arange(t, device=device) * p)[:, None]  # [T, 1]
    children, report = mutate(pop.genomes[(local + offset).flatten()], list(streams.mutation),
                              p, rules.resolution, rules.genome)
    # 2. Only the children are evaluated.
    morph, fitness, diverged, valid, evals, seconds = _evaluate(children, rules, evaluate, t, p)
    # 3. Ages.
    kind = report.kind.to(device).view(t, p)
    changed = report.voxels_changed.to(device).view(t, p)
    synapses = report.synapses_changed.to(device).view(t, p)
    birth, table = child_births(
        protection=rules.protections, generation=g, parent_birth=torch.gather(pop.birth, 1, local),
        kind=kind, voxels_changed=changed, morph=morph, table=pop.table,
        min_changed=rules.min_changed,
        synapses_changed=synapses, min_synapses=rules.min_synapses,
    )
    ids = g * p + torch.arange(p, device=device).expand(t, p)  # [T, P], after 0..gP-1
    parent_ids = torch.gather(pop.ids, 1, local)
    # 4. Selection among the 2P: parents first, then children.
    pool = {
        name: torch.cat([getattr(pop, name), child], 1)
        for name, child in (("ids", ids), ("parent_ids", parent_ids), ("morph", morph),
                            ("kind", kind), ("voxels_changed", changed), ("birth", birth),
                            ("fitness", fitness), ("diverged", diverged), ("valid", valid),
                            ("synapses_changed", synapses))
    }  # each [T, 2P]
    age = g - pool["birth"]
    keep = select_survivors(pool["fitness"], age, pool["ids"], pool["valid"], survivors=p,
                            use_age=rules.use_age.to(device))  # [T, P]
    survived = torch.zeros_like(pool["valid"]).scatter_(1, keep, True)
    # Genome j of trial t lives at t*P + j among parents, T*P + t*P + (j - P) among children.
    genome_index = torch.where(keep < p, keep + offset, t * p + offset + keep - p)
    new = Population(
        generation=g,
        genomes=Genomes.cat([pop.genomes, children])[genome_index.flatten()],
        table=table,
        **{name: torch.gather(value, 1, keep) for name, value in pool.items()},
    )
    record = GenerationRecord(
        generation=g, seeds=torch.tensor(streams.seeds), protections=rules.protections,
        thresholds=rules.thresholds, ids=pool["ids"],
        parent_ids=pool["parent_ids"], morph=pool["morph"], kind=pool["kind"],
        voxels_changed=pool["voxels_changed"], age=age, fitness=pool["fitness"],
        diverged=pool["diverged"], survived=survived, evaluations=evals, physics_seconds=seconds,
        synapses_changed=pool["synapses_changed"],
    )
    return new, record
