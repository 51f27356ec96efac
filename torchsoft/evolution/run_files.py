"""The files of a run directory that a run rewrites as it goes: run.json and the champions.

Both are deterministic and written atomically, so a relaunch rewriting them is harmless
(run.py). The history, the checkpoint and the recordings have modules of their own
(telemetry.history, evolution.checkpoint, telemetry.recording).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

import torchsoft as ts
from torchsoft.body import express
from torchsoft.durable import write_atomically
from torchsoft.evolution.population import Population
from torchsoft.evolution.settings import EvolveSettings
from torchsoft.evolution.step import Rules


@dataclasses.dataclass(frozen=True)
class RunFiles:
    """A run directory's run.json and champion files.

    Fields:
        run_dir: the directory.
        seeds: [T] trial seeds, in batch order.
        names: [T] each trial's file stem (:func:`trial_names`).
        rules: the trials' rules (protection, threshold, resolution).
        sim: the physics settings the champions were evaluated with.
        code: the physics code (model.physics_code) that evaluated them.
        task: the task's name (conf/task/), recorded with the champions.
    """

    run_dir: Path
    seeds: tuple[int, ...]
    names: tuple[str, ...]
    rules: Rules
    sim: ts.SimConfig
    code: str
    task: str = "flat"

    def prepare(self, s: EvolveSettings, identity: dict) -> None:
        """Remove what a killed launch left half-written, then write run.json."""
        remove_temporaries(self.run_dir)
        single = s.treatments[0] if len(s.treatments) == 1 else None
        write_json(self.run_dir / "run.json", {
            # protection and threshold: the run's one treatment, null in a mixed run.
            "protection": None if single is None else single.protection,
            "threshold": None if single is None else single.threshold,
            "treatments": [{**dataclasses.asdict(t), "label": t.label,
                            "seeds": list(range(s.seed, s.seed + s.trials))}
                           for t in s.treatments],
            "resolution": s.resolution,
            "seeds": list(self.seeds), "seed": s.seed, "trials": s.trials,
            "generations": s.generations, "population": s.population, "device": s.device,
            "task": s.task, "world": self.sim.world.describe(), "fitness": self.sim.fitness,
            "model": self.sim.model, "physics_code": self.code, "sim": identity["sim"],
            "genome": identity["genome"],
        })

    def save_champions(self, pop: Population, tag: str) -> None:
        """Each trial's fittest robot as ``champions/<name>-<tag>.npz`` (ts.save_robots),
        with the settings and the physics code it was evaluated with."""
        best = pop.best()  # [T]
        robots = champions(pop, self.rules)
        sim_fields = dataclasses.asdict(self.sim)
        rules = self.rules
        for t, (seed, name) in enumerate(zip(self.seeds, self.names, strict=True)):
            j = int(best[t])
            ts.save_robots(
                self.run_dir / "champions" / f"{name}-{tag}.npz", robots[t],
                metadata={"seed": seed, "generation": pop.generation, "id": int(pop.ids[t, j]),
                          "morph_id": int(pop.morph[t, j]),
                          "fitness": float(pop.fitness[t, j]), "age": int(pop.age()[t, j]),
                          "protection": rules.protections[t],
                          "threshold": rules.thresholds[t], "resolution": rules.resolution,
                          "task": self.task, "sim": sim_fields, "physics_code": self.code},
            )


def write_json(path: Path, obj: dict) -> None:
    text = json.dumps(obj, indent=2, default=list) + "\n"
    write_atomically(path, lambda f: f.write(text.encode()))


def remove_temporaries(run_dir: Path) -> None:
    """Temp files a killed launch left behind (their atomic renames never happened)."""
    for pattern in ("checkpoint.pt*.tmp", "*.json*.tmp", "history.parquet.tmp",
                    "champions/*.tmp"):
        for path in run_dir.glob(pattern):
            path.unlink(missing_ok=True)


def champions(pop: Population, rules: Rules) -> ts.Robots:
    """[T] each trial's fittest robot."""
    best = pop.best()  # [T]
    index = best + torch.arange(pop.trials, device=best.device) * pop.size
    return express(pop.genomes[index], rules.resolution, rules.genome)


def best_ids(pop: Population) -> np.ndarray:
    """[T] id of each trial's fittest robot."""
    return torch.gather(pop.ids, 1, pop.best()[:, None])[:, 0].cpu().numpy()


def trial_names(s: EvolveSettings) -> tuple[str, ...]:
    """[T] file stems: ``trial-<seed>``, or ``<treatment>-trial-<seed>`` in a mixed run."""
    mixed = len(s.treatments) > 1
    return tuple(f"{t.label}-trial-{seed}" if mixed else f"trial-{seed}"
                 for t in s.treatments for seed in range(s.seed, s.seed + s.trials))
