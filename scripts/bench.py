#!/usr/bin/env python
"""Physics (and genome) throughput at the paper's settings, printed as JSON.

    python scripts/bench.py [--quick] [--threads N] [--model beam|lattice]
                            [--backend auto|eager|native] [--device cpu|cuda]
                            [--dtype float32|float64] [--no-genome]

Bodies are random viable CPPN bodies (the initial population of the evolution), with
random controllers. An evaluation is the paper's: 0.5 s settle, then 20 cycles at each
robot's own frequency. ``--quick`` runs 2 cycles and scales evaluations/s by the
step count, so the figure stays an estimate of full evaluations; ``--steps N`` times
only about N steps (the settle) and scales likewise. "Nodes" are what the
model integrates: corner nodes for the lattice, voxels (rigid bodies) for the beam model.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import torchsoft.openmp  # noqa: F401  (before torch: idle OpenMP workers sleep)

# isort: split
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

import torchsoft as ts  # noqa: E402
from torchsoft.body import express  # noqa: E402
from torchsoft.genome import GenomeConfig  # noqa: E402
from torchsoft.physics.config import FRICTIONS  # noqa: E402
from torchsoft.physics.lattice.lattice import build_lattice  # noqa: E402
from torchsoft.physics.model import (
    evaluation_steps,  # noqa: E402
    resolve_backend,  # noqa: E402
)
from torchsoft.physics.world import WORLDS  # noqa: E402
from torchsoft.variation import init_population  # noqa: E402

CASES = ((5, 25), (5, 750), (10, 25))


def random_bodies(resolution: int, count: int, seed: int = 0) -> ts.Robots:
    per_trial = 25
    trials = -(-count // per_trial)
    gens = [torch.Generator().manual_seed(seed * 1000 + t) for t in range(trials)]
    cfg = GenomeConfig()
    return express(init_population(gens, per_trial, resolution, cfg), resolution, cfg)[:count]


def bench_physics(resolution: int, count: int, cfg: ts.SimConfig, repeats: int,
                  steps: int | None = None) -> dict:
    robots = random_bodies(resolution, count)
    full = ts.SimConfig(**{**cfg.__dict__, "cycles": 20.0})
    if cfg.model == "lattice":
        lat = build_lattice(robots, full.replace(device="cpu"))
        nodes = (lat.mass > 0).flatten(0, 2).sum(0).double()  # [B]
    else:
        nodes = robots.present.flatten(1).sum(1).double()  # [B] voxels
    full_steps = evaluation_steps(robots, full.replace(device="cpu")).double()
    warm = ts.simulate(robots[:1], cfg.replace(cycles=0.1))  # warm-up (kernel build)
    if steps is not None:  # time about `steps` steps (the settle only) and scale
        cfg = cfg.replace(settle_time=steps * float(warm.dt[0]), cycles=0.0)
    times, res = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = ts.simulate(robots, cfg)
        if cfg.torch_device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    wall = statistics.median(times)
    steps = res.steps.double().cpu()
    scale = float(full_steps.sum() / steps.sum())  # quick runs -> full evaluations
    node_steps = float((nodes * steps).sum())
    return {
        "R": resolution,
        "B": count,
        "evaluations_per_s": round(count / (wall * scale), 3),
        "node_steps_per_s": round(node_steps / wall, 1),
        "robot_steps_per_s": round(float(steps.sum()) / wall, 1),
        "wall_s": [round(t, 3) for t in times],
        "dt_s": float(res.dt.double().mean()),
        "steps_per_evaluation": round(float(full_steps.mean()), 1),
        "nodes_per_robot": round(float(nodes.mean()), 1),
        "diverged": int(res.diverged.sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 cycles instead of 20")
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--model", default="beam", choices=["beam", "lattice"])
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=None,
                    help="time only about this many steps per case and scale to full "
                         "evaluations (for slow paths; the step count sets no physics)")
    ap.add_argument("--cases", default=",".join(f"{r}x{b}" for r, b in CASES),
                    help="comma-separated RxB, e.g. 5x25,5x750,10x25")
    ap.add_argument("--no-genome", action="store_true", help="skip the genome figures")
    ap.add_argument("--world", default="flat", choices=list(WORLDS),
                    help="the ground (its defaults, physics/world.py; docs/tasks.md)")
    ap.add_argument("--friction", default="preset", choices=list(FRICTIONS))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = ts.SimConfig(model=args.model, backend=args.backend, device=args.device,
                       dtype=args.dtype, cycles=2.0 if args.quick else 20.0,
                       world=args.world, friction=args.friction)
    out = {
        "machine": {"cpu": _cpu_name(), "cores": _cores(), "torch_threads": args.threads,
                    "torch": torch.__version__, "python": platform.python_version()},
        "settings": {"model": args.model, "backend": args.backend, "device": args.device,
                     "dtype": args.dtype, "quick": args.quick, "steps": args.steps,
                     "world": cfg.world.describe(), "friction": cfg.preset.floor_friction,
                     "cycles": cfg.cycles,
                     "settle_time": cfg.settle_time},
        "physics": [],
    }
    for case in args.cases.split(","):
        r, b = (int(v) for v in case.split("x"))
        out["physics"].append(bench_physics(r, b, cfg, args.repeats, args.steps))
    out["settings"]["ran"] = resolve_backend(cfg)  # after the runs: auto may have fallen back
    if not args.no_genome:
        from bench_genome import bench_genome

        out["genome"] = bench_genome(resolutions=(5, 10), children=750, repeats=2)
        torch.set_num_threads(args.threads)
    out["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    if args.device.startswith("cuda"):
        out["peak_cuda_mb"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    print(json.dumps(out, indent=2))


def _cpu_name() -> str:
    """The CPU's model name, with (on Linux x86) its family, model and widest vector
    extension: VMs often report only "AMD EPYC", which covers CPUs twice apart in speed."""
    try:
        info = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            info.setdefault(key.strip(), value.strip())
    except OSError:
        return platform.processor()
    name = info.get("model name") or platform.processor()
    if "cpu family" in info and "model" in info:
        flags = info.get("flags", "").split()
        vector = next((v for v in ("avx512f", "avx2", "avx") if v in flags), "no AVX")
        name += f" (family {info['cpu family']} model {info['model']}, {vector.upper()})"
    return name


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


if __name__ == "__main__":
    main()
