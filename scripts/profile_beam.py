#!/usr/bin/env python
"""Where the beam model's native kernel spends its time, printed as JSON.

    python scripts/profile_beam.py [--cases 5x750,10x25] [--threads N] [--cycles C]
        [--voxelyze vx1|vx2]

Builds the kernel with its stage timers (TORCHSOFT_PROFILE=1: a separate cached build,
the same arithmetic), simulates the bench's random CPPN bodies (scripts/bench.py) for
0.5 s settle + C cycles under the default physics (VX1) or, with ``--voxelyze vx2``, the
Voxelyze library's (SimConfig.voxelyze2, with its volumetric stress), and reports per case
the wall time and each stage's share: the actuation clock and rest sizes, the link rows,
near-list upkeep, contacts, the voxel update, each call's copies of its tiles into the
kernel's buffers and back, and the volumetric stress's per-voxel terms ("volume", VX2
only), as shares of the wall time and as thread-nanoseconds per robot-step; "outside" is
the wall time the kernel's threads spent in none of them (Python between calls, building
the model, divergence checks, threads waiting for each other).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torchsoft.openmp  # noqa: F401  (before torch: idle OpenMP workers sleep)

# isort: split
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import random_bodies  # noqa: E402

import torchsoft as ts  # noqa: E402
from torchsoft.physics.beam import native  # noqa: E402
from torchsoft.physics.config import VOXELYZES  # noqa: E402


def profile_case(resolution: int, count: int, cfg: ts.SimConfig, threads: int) -> dict:
    robots = random_bodies(resolution, count)
    ts.simulate(robots[:1], cfg.replace(cycles=0.1))  # warm-up (kernel build)
    native.stage_seconds()  # reset the timers
    t0 = time.perf_counter()
    res = ts.simulate(robots, cfg)
    wall = time.perf_counter() - t0
    stages = native.stage_seconds()
    robot_steps = float(res.steps.double().sum())
    busy = sum(stages.values()) / threads
    return {
        "R": resolution,
        "B": count,
        "wall_s": round(wall, 3),
        "robot_steps": int(robot_steps),
        "stage_share": {k: round(v / threads / wall, 4) for k, v in stages.items()}
        | {"outside": round(max(0.0, wall - busy) / wall, 4)},
        "stage_ns_per_robot_step": {k: round(v * 1e9 / robot_steps, 1)
                                    for k, v in stages.items()},
    }


def main() -> None:
    os.environ[native.PROFILE_ENV] = "1"  # the build with stage timers, from here on
    native.library.cache_clear()
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", default="5x750,10x25", help="comma-separated RxB")
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    ap.add_argument("--cycles", type=float, default=20.0,
                    help="actuation cycles after the 0.5 s settle (the paper: 20)")
    ap.add_argument("--voxelyze", choices=VOXELYZES, default="vx1",
                    help="vx1: the default physics (the paper's simulator); vx2: the Voxelyze "
                         "library's (SimConfig.voxelyze2)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if not native.available():
        sys.exit("error: the beam kernel did not build (needs g++); nothing to profile")
    preset = ts.SimConfig.voxelyze2 if args.voxelyze == "vx2" else ts.SimConfig
    cfg = preset(model="beam", cycles=args.cycles)
    cases = [tuple(int(v) for v in case.split("x")) for case in args.cases.split(",")]
    out = {"threads": args.threads, "cycles": args.cycles, "voxelyze": args.voxelyze,
           "cases": [profile_case(r, b, cfg, args.threads) for r, b in cases]}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
