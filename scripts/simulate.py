#!/usr/bin/env python
"""Simulate the robots in a robot file and print each one's result as a JSON line.

    python scripts/simulate.py FILE [field=value ...]

Fields are ts.SimConfig fields, e.g. ``cycles=5 floor=false gravity=[0,0,-9.81]``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import torchsoft as ts


def parse_overrides(items: list[str]) -> dict:
    """``key=value`` strings -> SimConfig keyword arguments (values read as JSON)."""
    fields = {f.name: f for f in dataclasses.fields(ts.SimConfig)}
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"{key}: not a SimConfig field; allowed: {', '.join(fields)}")
        if raw.lower() in ("true", "false"):
            value = raw.lower() == "true"
        else:
            try:
                value = json.loads(raw)
            except json.JSONDecodeError:
                value = raw  # a bare string such as dtype=float64
        if isinstance(fields[key].default, float) and type(value) is int:
            value = float(value)
        out[key] = value
    return out


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else 2
    try:
        cfg = ts.SimConfig(**parse_overrides(argv[1:]))
        robots = ts.load_robots(argv[0], device=cfg.device)
        res = ts.simulate(robots, cfg)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for i in range(robots.batch_size):
        fit = float(res.fitness[i])
        print(json.dumps({
            "robot": i,
            "fitness": fit if math.isfinite(fit) else None,
            "displacement": [None if math.isnan(float(c)) else float(c)
                             for c in res.displacement[i]],
            "diverged": bool(res.diverged[i]),
            "dt": float(res.dt[i]),
            "steps": int(res.steps[i]),
        }))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
