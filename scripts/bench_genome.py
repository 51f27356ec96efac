"""Genome and phenotype figures: seconds per generation of mutation (with retries)
plus rendering, for `children` children at each resolution (issue 3).

Imported by scripts/bench.py; runnable alone: `python scripts/bench_genome.py`.
Trials of 25 children each, as in the paper's population; threads = 1.
"""

from __future__ import annotations

import json
import time

import torchsoft.openmp  # noqa: F401  (before torch: idle OpenMP workers sleep)

# isort: split
import torch

from torchsoft.body import express
from torchsoft.genome import GenomeConfig
from torchsoft.variation import init_population, mutate


def bench_genome(resolutions: tuple[int, ...] = (5, 10), children: int = 750,
                 repeats: int = 3, seed: int = 0) -> dict:
    """Time init, and mutate + express of `children` children, per resolution.

    Returns:
        {"genome_R5": {"init_s": ..., "mutate_s": ..., "express_s": ...,
         "generation_s": ..., "mean_tries": ..., "failed": ...}, ...}; times are the
        best of `repeats` generations (mutating the previous generation's children).
    """
    torch.set_num_threads(1)
    per_trial = 25
    trials = max(1, children // per_trial)
    cfg = GenomeConfig()
    out: dict = {"threads": 1, "children": trials * per_trial}
    for r in resolutions:
        gens = [torch.Generator().manual_seed(seed * 1000 + t) for t in range(trials)]
        t0 = time.perf_counter()
        pop = init_population(gens, per_trial, r, cfg)
        init_s = time.perf_counter() - t0
        best = {"mutate_s": float("inf"), "express_s": float("inf")}
        tries, failed = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            kids, report = mutate(pop, gens, per_trial, r, cfg)
            t1 = time.perf_counter()
            express(kids, r, cfg)
            t2 = time.perf_counter()
            best["mutate_s"] = min(best["mutate_s"], t1 - t0)
            best["express_s"] = min(best["express_s"], t2 - t1)
            tries.append(report.tries.double().mean().item())
            failed.append(int((~report.success).sum()))
            pop = kids
        out[f"genome_R{r}"] = {
            "init_s": round(init_s, 3),
            "mutate_s": round(best["mutate_s"], 3),
            "express_s": round(best["express_s"], 3),
            "generation_s": round(best["mutate_s"] + best["express_s"], 3),
            "mean_tries": [round(x, 2) for x in tries],
            "failed": failed,
        }
    return out


if __name__ == "__main__":
    print(json.dumps(bench_genome(), indent=2))
