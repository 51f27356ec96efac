#!/usr/bin/env python
"""A one-voxel-thick cantilever under its own weight, in torchsoft and in Voxelyze.

    python scripts/voxelyze/cantilever.py [--vx2 DRIVER] [--free 7] [field=value ...]

One fixed voxel at x = 0 and ``--free`` voxels along +x, no floor, a small gravity so the
sag stays linear (tip deflection about 0.1% of the length), and enough global damping to
come to rest. The tip voxel centre's sag is divided by Euler-Bernoulli's, I = L^4 / 12, with
each voxel's weight m g as a point load at its centre ("lumped"), for two clamps: at the
fixed voxel's face (x = L/2) and at its centre (x = 0):
    sag = sum_i P a_i^2 (3 a_n - a_i) / (6 E I),  a_i = distance of voxel i from the clamp.
The continuous w l^4 / (8 E I) (l = free*L or (free+0.5)*L) is reported too. JSON on stdout.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parents[1]), str(HERE.parent), str(HERE)]

from compare_voxelyze import vx2_input  # noqa: E402
from simulate import parse_overrides  # noqa: E402

import torchsoft as ts  # noqa: E402


def beam(free: int) -> ts.Robots:
    material = torch.ones(1, free + 1, 1, 1, dtype=torch.long)
    fixed = torch.zeros_like(material, dtype=torch.bool)
    fixed[0, 0] = True
    return ts.Robots(material=material, phase=torch.zeros(material.shape),
                     frequency=torch.tensor([5.0]), fixed=fixed)


def euler_bernoulli(cfg: ts.SimConfig, free: int, clamp_at: float) -> dict:
    """Tip sag of the lumped and the continuous beam, clamp at x = clamp_at * L."""
    L = cfg.voxel_size
    weight = cfg.density * L**3 * abs(cfg.gravity[2])  # N per voxel
    EI = cfg.youngs_modulus * L**4 / 12
    a = [(i - clamp_at) * L for i in range(1, free + 1)]
    lumped = sum(weight * ai**2 * (3 * a[-1] - ai) for ai in a) / (6 * EI)
    length = (free + 0.5 - clamp_at) * L
    return {"lumped_m": lumped, "continuous_m": weight / L * length**4 / (8 * EI)}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vx2", help="scripts/voxelyze/vx2_driver built against Voxelyze")
    ap.add_argument("--free", type=int, default=7, help="free voxels (default 7)")
    ap.add_argument("overrides", nargs="*", help="SimConfig field=value")
    args = ap.parse_intermixed_args(argv)
    base = dict(floor=False, gravity=(0.0, 0.0, -0.01), global_damping=0.05, settle_time=6.0,
                cycles=0.0, dtype="float64")
    cfg = ts.SimConfig(**{**base, **parse_overrides(args.overrides)})
    robots = beam(args.free)
    face, centre = euler_bernoulli(cfg, args.free, 0.5), euler_bernoulli(cfg, args.free, 0.0)
    out = {"free_voxels": args.free, "euler_bernoulli_face": face,
           "euler_bernoulli_centre": centre}

    def ratios(sag: float) -> dict:
        return {"sag_m": sag, "over_face": sag / face["lumped_m"],
                "over_centre": sag / centre["lumped_m"],
                "over_face_continuous": sag / face["continuous_m"],
                "over_centre_continuous": sag / centre["continuous_m"]}

    res = ts.simulate(robots, cfg)
    out["torchsoft"] = ratios(-float(res.voxel_centers[0, -1, 0, 0, 2]
                                     - res.voxel_centers[0, 0, 0, 0, 2]))
    if args.vx2:
        text = subprocess.run([args.vx2, "-", "--positions"], input=vx2_input(robots, 0, cfg),
                              capture_output=True, text=True, check=True).stdout
        pos = json.loads(text)["positions"]
        out["vx2"] = ratios(-(pos[-1][2] - pos[0][2]))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
