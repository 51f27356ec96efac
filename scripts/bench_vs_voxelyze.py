#!/usr/bin/env python
"""torchsoft's speed against the paper's simulator (VX1) on the same bodies, as JSON.

    python scripts/bench_vs_voxelyze.py [--vx1 /tmp/torchsoft-voxelyze/voxelyze]
        [--cases 5x750,10x25,legged5x100] [--vx1-robots 100] [--threads 2] [--workers 2]
        [--repeats 3]

Each case is a batch of bodies: ``RxB`` random viable CPPN bodies of the evolution's
initial population (scripts/bench.py's), ``leggedRxB`` random legged robots (sparse). For
each, torchsoft runs the whole batch under both beam presets (``SimConfig()``, VX1-
compatible, and ``SimConfig.voxelyze2()``), the paper's full evaluation (0.5 s settle + 20
cycles), median of ``--repeats``. With VX1, each repeat of the default preset is followed
at once by ``--workers`` VX1 processes on the batch's first ``--vx1-robots`` bodies, from
the VXA files ``ts.save_vxa`` writes (VX1's cost per body does not depend on the batch):
the two alternate, so a shared machine's drift reaches both alike. The ratio is the median
of the repeats' ratios of torchsoft's default preset to VX1, both in evaluations/s.
Without ``--vx1`` (or when the binary is missing) only torchsoft's figures are printed.
Build VX1 with ``scripts/voxelyze/build_vx1.sh``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torchsoft.openmp  # noqa: F401  (before torch: idle OpenMP workers sleep)

# isort: split
import torch

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

from bench import _cores, _cpu_name, random_bodies  # noqa: E402
from compare_voxelyze import run_reference  # noqa: E402

import torchsoft as ts  # noqa: E402
from torchsoft.body.legged import legged_robots  # noqa: E402

PRESETS = {"vx1": ts.SimConfig, "vx2": ts.SimConfig.voxelyze2}


def bodies(case: str) -> ts.Robots:
    """The bodies of a case: 'RxB' CPPN bodies or 'leggedRxB' legged robots."""
    legged = case.startswith("legged")
    try:
        r, b = (int(v) for v in case.removeprefix("legged").split("x"))
    except ValueError:
        raise ValueError(f"cases: {case!r} is not RxB or leggedRxB (e.g. 5x750, "
                         "legged5x100)") from None
    if legged:
        return legged_robots(b, r, generator=torch.Generator().manual_seed(0))
    return random_bodies(r, b)


def time_torchsoft(robots: ts.Robots, cfg: ts.SimConfig, repeats: int,
                   between: Callable[[], None] | None = None) -> dict:
    """The batch's evaluations/s (median of ``repeats``), calling ``between`` after each."""
    ts.simulate(robots[:1], cfg.replace(cycles=0.1))  # warm-up (kernel build)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = ts.simulate(robots, cfg)
        times.append(time.perf_counter() - t0)
        if between is not None:
            between()
    wall = statistics.median(times)
    return {"evaluations_per_s": round(robots.batch_size / wall, 2),
            "wall_s": [round(t, 4) for t in times], "dt_s": float(res.dt.double().mean()),
            "diverged": int(res.diverged.sum())}


def run_case(case: str, args: argparse.Namespace) -> dict:
    robots = bodies(case)
    out = {"case": case, "B": robots.batch_size,
           "voxels_per_robot": round(float(robots.present.flatten(1).sum(1).double().mean()), 1)}
    n = min(args.vx1_robots, robots.batch_size)
    vx1_walls: list[float] = []

    def vx1_binary() -> None:
        _, wall = run_reference("vx1", args.vx1, robots[:n], ts.SimConfig(), args.workers)
        vx1_walls.append(wall)

    for name, preset in PRESETS.items():
        between = vx1_binary if args.vx1 and name == "vx1" else None
        out[name] = time_torchsoft(robots, preset(), args.repeats, between)
    if args.vx1:
        ratios = [(robots.batch_size / ours) / (n / theirs)
                  for ours, theirs in zip(out["vx1"]["wall_s"], vx1_walls, strict=True)]
        out["vx1_binary"] = {"robots": n, "processes": args.workers,
                             "evaluations_per_s": round(n / statistics.median(vx1_walls), 2),
                             "wall_s": [round(t, 4) for t in vx1_walls]}
        out["ratio_vs_vx1"] = round(statistics.median(ratios), 2)
        out["ratios_vs_vx1"] = [round(r, 2) for r in ratios]
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vx1", help="the paper-era command-line voxelyze (build_vx1.sh)")
    ap.add_argument("--cases", default="5x750,10x25,legged5x100")
    ap.add_argument("--vx1-robots", type=int, default=100,
                    help="bodies of each case VX1 runs (its cost per body is fixed)")
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--workers", type=int, default=2, help="parallel VX1 processes")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    if args.vx1 and not (os.path.isfile(args.vx1) and os.access(args.vx1, os.X_OK)):
        print(f"note: --vx1 {args.vx1!r} is not an executable file; torchsoft's figures "
              "only (build it with scripts/voxelyze/build_vx1.sh)", file=sys.stderr)
        args.vx1 = None
    for name in ("vx1_robots", "threads", "workers", "repeats"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')}: must be >= 1", file=sys.stderr)
            return 2
    torch.set_num_threads(args.threads)
    try:
        cases = [run_case(c, args) for c in args.cases.split(",")]
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps({"machine": {"cpu": _cpu_name(), "cores": _cores(),
                                  "torch_threads": args.threads, "torch": torch.__version__},
                      "cases": cases}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
