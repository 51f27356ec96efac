#!/usr/bin/env python
"""Compare torchsoft with Voxelyze robot by robot, and print the result as JSON.

    python scripts/compare_voxelyze.py (--vx2 DRIVER | --vx1 VOXELYZE) [--robots FILE.npz]
        [-n 100] [--resolution 5] [--controller random|wave] [--seed 0] [--workers 2]
        [-o OUT.json] [field=value ...]

References (build them outside this repository):
- ``--vx2 PATH``: scripts/voxelyze/vx2_driver, our driver of the Voxelyze library
  (jonhiller/Voxelyze); build with ``scripts/voxelyze/build_vx2_driver.sh CHECKOUT``.
- ``--vx1 PATH``: the paper-era command-line ``voxelyze`` (ncheney/morphological-innovation-
  protection, voxcad-code-2014); build with ``scripts/voxelyze/build_vx1.sh CHECKOUT``. It runs
  the VXA file that ``ts.save_vxa`` writes, as the paper's runs did.

Robots are ``--robots FILE.npz`` (simulated with the settings the file stores, a
champion's, else the defaults, as in simulate.py) or N seeded random legged robots
(torchsoft.body.legged); ``--controller neural`` gives them closed-loop networks whose
synapses a random controller CPPN paints (torchsoft.control.neural), for ``--vx1`` built
with ``build_vx1.sh --neural``.
``field=value`` sets SimConfig fields (e.g. ``model=beam self_collision=false``); the
references get the same world, materials, damping, dt fraction, amplitude and duration.
The JSON holds per-robot fitness pairs, Spearman and Pearson correlations, the median
per-robot ratio and the ratio of mean distances, and wall times: torchsoft's batch
evaluations/s, one Voxelyze process's evaluations/s, and ``--workers`` processes in parallel.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
from scipy import stats

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]  # this checkout's torchsoft, and simulate.py

from simulate import file_settings, parse_overrides  # noqa: E402

import torchsoft as ts  # noqa: E402
from torchsoft.body.legged import CONTROLLERS, legged_robots  # noqa: E402

BUILD_HINT = {
    "vx2": "build it with: scripts/voxelyze/build_vx2_driver.sh /path/to/jonhiller/Voxelyze",
    "vx1": "build it with: scripts/voxelyze/build_vx1.sh "
           "/path/to/morphological-innovation-protection",
}


def neural_legged(n: int, resolution: int, seed: int) -> ts.Robots:
    """N random legged bodies with the synapses of N random controller CPPNs (controller
    'neural'), seeded."""
    from torchsoft.body import express
    from torchsoft.genome import GenomeConfig
    from torchsoft.variation import init_population

    bodies = legged_robots(n, resolution, generator=torch.Generator().manual_seed(seed))
    cfg = GenomeConfig(controller="neural")
    genomes = init_population([torch.Generator().manual_seed(seed)], n, resolution, cfg)
    return ts.Robots(material=bodies.material, phase=torch.zeros(bodies.material.shape),
                     frequency=torch.full((n,), 10.0), synapses=express(genomes, resolution,
                                                                        cfg).synapses)


def vx2_input(robots: ts.Robots, i: int, cfg: ts.SimConfig) -> str:
    """The driver's text format (scripts/voxelyze/vx2_driver.cpp) for robot ``i``."""
    m = robots.material[i].cpu().numpy()
    p = robots.phase[i].cpu().double().numpy()
    fx = None if robots.fixed is None else robots.fixed[i].cpu().numpy()
    k0 = int(np.nonzero(m.any(axis=(0, 1)))[0][0])
    cells = np.argwhere(m > 0)
    lines = ["torchsoft-vx2 1",
             " ".join(repr(float(v)) for v in (
                 cfg.voxel_size, cfg.youngs_modulus, cfg.hard_modulus, cfg.density,
                 cfg.poisson_ratio, cfg.static_friction, cfg.kinetic_friction,
                 cfg.internal_damping, cfg.global_damping, cfg.floor_damping)),
             " ".join(str(v) for v in (
                 cfg.gravity[2], int(cfg.floor), int(cfg.self_collision),
                 cfg.dt_fraction, cfg.settle_time, cfg.cycles, cfg.amplitude,
                 float(robots.frequency[i]))),
             str(len(cells))]
    for x, y, z in cells:
        fixed = int(fx[x, y, z]) if fx is not None else 0
        lines.append(f"{x} {y} {z - k0} {int(m[x, y, z])} {float(p[x, y, z])!r} {fixed}")
    return "\n".join(lines) + "\n"


def run_vx2(driver: str, robots: ts.Robots, i: int, cfg: ts.SimConfig, tmp: Path) -> dict:
    t0 = time.perf_counter()
    out = subprocess.run([driver, "-"], input=vx2_input(robots, i, cfg), capture_output=True,
                         text=True, check=True)
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    rec["process_wall_s"] = time.perf_counter() - t0
    return rec


def run_vx1(binary: str, robots: ts.Robots, i: int, cfg: ts.SimConfig, tmp: Path) -> dict:
    vxa, fit = tmp / f"robot_{i}.vxa", tmp / f"robot_{i}_fitness.xml"
    ts.save_vxa(vxa, robots, cfg, index=i, fitness_file=str(fit))
    t0 = time.perf_counter()
    # its main() returns 1 on success and 0 on failure, so judge by the fitness file
    subprocess.run([binary, "-f", str(vxa)], capture_output=True, cwd=tmp)
    wall = time.perf_counter() - t0
    if not fit.is_file():
        return {"fitness": None, "diverged": True, "process_wall_s": wall}
    distance = float(ET.parse(fit).getroot().findtext("Fitness/Distance"))
    ok = math.isfinite(distance)
    return {"fitness": distance if ok else None, "diverged": not ok, "process_wall_s": wall}


def run_reference(kind: str, path: str, robots: ts.Robots, cfg: ts.SimConfig,
                  workers: int) -> tuple[list[dict], float]:
    """Every robot through one reference, ``workers`` processes at a time."""
    run = run_vx2 if kind == "vx2" else run_vx1
    with tempfile.TemporaryDirectory(prefix="torchsoft-voxelyze-") as tmp:
        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=workers) as pool:
            recs = list(pool.map(lambda i: run(path, robots, i, cfg, Path(tmp)),
                                 range(robots.batch_size)))
        return recs, time.perf_counter() - t0


def agreement(ours: list[float | None], ref: list[float | None]) -> dict:
    pairs = [(a, b) for a, b in zip(ours, ref, strict=True) if a is not None and b is not None]
    if len(pairs) < 3:
        return {"robots_compared": len(pairs)}
    a, b = np.array(pairs).T
    ratios = [x / y for x, y in pairs if y > 1e-3]
    return {
        "robots_compared": len(pairs),
        "spearman": float(stats.spearmanr(a, b).statistic),
        "pearson": float(stats.pearsonr(a, b).statistic),
        "median_ratio": float(statistics.median(ratios)) if ratios else None,
        "ratio_of_means": float(a.mean() / b.mean()) if b.mean() > 0 else None,
        "mean_torchsoft": float(a.mean()),
        "mean_reference": float(b.mean()),
    }


def caveats(kind: str, cfg: ts.SimConfig) -> list[str]:
    """Settings of ``cfg`` that the reference ``kind`` cannot follow."""
    notes = []
    if cfg.model == "beam" and cfg.voxelyze != kind:
        # the comparison is allowed (it is how the presets' disagreement was measured)
        notes.append(f"comparing voxelyze={cfg.voxelyze} with {kind.upper()}; give "
                     + ("voxelyze=vx2 volumetric=true" if kind == "vx2" else "voxelyze=vx1")
                     + f" to run {kind.upper()}'s physics")
    if kind == "vx2" and cfg.model == "beam" and not cfg.volumetric and cfg.poisson_ratio:
        # Voxelyze has no such switch: its volume effects follow the Poisson ratio
        notes.append("volumetric=false has no Voxelyze counterpart; VX2 keeps its volume "
                     f"effects at poisson_ratio={cfg.poisson_ratio} (give poisson_ratio=0 to "
                     "turn them off in both)")
    return notes


def compare(robots: ts.Robots, cfg: ts.SimConfig, references: dict[str, str],
            workers: int) -> dict:
    ts.simulate(robots[:1], cfg.replace(cycles=0.1))  # warm-up (kernel build)
    t0 = time.perf_counter()
    res = ts.simulate(robots, cfg)
    ts_wall = time.perf_counter() - t0
    ours = [float(f) if not d and math.isfinite(float(f)) else None
            for f, d in zip(res.fitness, res.diverged, strict=True)]
    n = robots.batch_size
    report = {
        "robots": n,
        "sim": cfg.record(),
        "torchsoft": {"fitness": ours, "dt": float(res.dt.double().mean()),
                      "diverged": int(res.diverged.sum()), "wall_s": ts_wall,
                      "evaluations_per_s": n / ts_wall},
    }
    for kind, path in references.items():
        for note in caveats(kind, cfg):
            print(f"note: {note}", file=sys.stderr)
        single, single_wall = run_reference(kind, path, robots, cfg, 1)
        parallel_wall = None
        if workers > 1:
            _, parallel_wall = run_reference(kind, path, robots, cfg, workers)
        ref = [r["fitness"] for r in single]
        report[kind] = {
            "path": path,
            "fitness": ref,
            "diverged": sum(bool(r.get("diverged")) for r in single),
            "dt": single[0].get("dt"),
            "wall_s_per_robot": [r["process_wall_s"] for r in single],
            "evaluations_per_s_1_process": n / single_wall,
            f"evaluations_per_s_{workers}_processes":
                n / (parallel_wall if parallel_wall is not None else single_wall),
            "agreement": agreement(ours, ref),
        }
    return report


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vx2", help="path to scripts/voxelyze/vx2_driver (Voxelyze library)")
    ap.add_argument("--vx1", help="path to the paper-era command-line voxelyze")
    ap.add_argument("--robots", help="a robot file (.npz) instead of random legged robots")
    ap.add_argument("-n", type=int, default=100, help="random legged robots (default 100)")
    ap.add_argument("--resolution", type=int, default=5)
    ap.add_argument("--controller", choices=(*CONTROLLERS, "neural"), default="random")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2, help="parallel Voxelyze processes")
    ap.add_argument("-o", "--output", help="write the JSON here as well as to stdout")
    ap.add_argument("overrides", nargs="*", help="SimConfig field=value")
    args = ap.parse_intermixed_args(argv)
    references = {k: v for k, v in (("vx2", args.vx2), ("vx1", args.vx1)) if v}
    if not references:
        print("error: give --vx2 DRIVER and/or --vx1 VOXELYZE.\n  vx2: " + BUILD_HINT["vx2"]
              + "\n  vx1: " + BUILD_HINT["vx1"], file=sys.stderr)
        return 2
    for kind, path in references.items():
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            print(f"error: --{kind} {path!r} is not an executable file; {BUILD_HINT[kind]}",
                  file=sys.stderr)
            return 2
    try:
        overrides = parse_overrides(args.overrides)
        if args.robots:  # under the settings the file stores (a champion's), as simulate.py
            robots, metadata = ts.load_robots_with_metadata(args.robots)
            cfg, source = file_settings(metadata, overrides, "compare_voxelyze")
            print(source, file=sys.stderr)
        else:
            cfg = ts.SimConfig(**overrides)
            if args.controller == "neural":
                robots = neural_legged(args.n, args.resolution, args.seed)
            else:
                gen = torch.Generator().manual_seed(args.seed)
                robots = legged_robots(args.n, args.resolution, generator=gen,
                                       controller=args.controller)
        if args.workers < 1:
            raise ValueError(f"workers: must be >= 1, got {args.workers}")
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    report = compare(robots, cfg, references, args.workers)
    report["robot_source"] = args.robots or {"legged": args.n, "resolution": args.resolution,
                                             "controller": args.controller, "seed": args.seed}
    text = json.dumps(report)
    if args.output:
        Path(args.output).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
