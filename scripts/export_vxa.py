#!/usr/bin/env python
"""Write the robots of a robot file as VXA files for the paper's VoxCad/Voxelyze.

    python scripts/export_vxa.py FILE.npz [-o OUT] [--index I] [field=value ...]

One robot: OUT (default FILE.vxa). Several: OUT_0.vxa, OUT_1.vxa, ... (or only --index I).
The settings are those stored in the file (a champion's ``sim`` metadata), else the
``ts.SimConfig`` defaults, as in simulate.py; ``field=value`` overrides win, e.g.
``cycles=5 self_collision=false``. Which settings were used goes to stderr. The mapping from
SimConfig to VXA fields is in docs/voxelyze.md ("VXA export"). Open a file in VoxCad, or run
it with the paper-era command-line simulator: ``voxelyze -f OUT.vxa``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]  # this checkout's torchsoft, and simulate.py

from simulate import file_settings, parse_overrides  # noqa: E402

import torchsoft as ts  # noqa: E402


def output_paths(source: Path, out: str | None, indices: list[int], batch: int) -> list[Path]:
    base = Path(out) if out else source.with_suffix(".vxa")
    if batch == 1 or len(indices) == 1 and out:
        return [base]
    return [base.with_name(f"{base.stem}_{i}.vxa") for i in indices]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="a torchsoft robot file (.npz)")
    ap.add_argument("-o", "--output", help="the .vxa file (or name stem for several)")
    ap.add_argument("--index", type=int, help="write only this robot of the file")
    ap.add_argument("overrides", nargs="*", help="SimConfig field=value")
    args = ap.parse_intermixed_args(argv)
    try:
        overrides = parse_overrides(args.overrides)
        robots, metadata = ts.load_robots_with_metadata(args.file)
        cfg, source = file_settings(metadata, overrides, "export_vxa")
        b = robots.batch_size
        if args.index is not None and not 0 <= args.index < b:
            raise ValueError(f"index: must be in 0..{b - 1}, got {args.index}")
        indices = [args.index] if args.index is not None else list(range(b))
        paths = output_paths(Path(args.file), args.output, indices, b)
        print(source, file=sys.stderr)
        for i, path in zip(indices, paths, strict=True):
            ts.save_vxa(path, robots, cfg, index=i)
            print(path)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
