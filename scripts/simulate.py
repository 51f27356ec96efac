#!/usr/bin/env python
"""Simulate the robots in a robot file and print each one's result as a JSON line.

    python scripts/simulate.py FILE [field=value ...]

The simulation settings are those stored in the file (a champion's ``sim`` metadata, the
settings it was evaluated with), else the ``ts.SimConfig`` defaults; ``field=value``
overrides win, e.g. ``cycles=5 floor=false gravity=[0,0,-9.81]``. The device is not taken
from the file (``device=cuda`` to choose it). Which settings were used goes to stderr.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import torchsoft as ts
from torchsoft.physics.config import recorded_settings
from torchsoft.physics.model import physics_code

FIELDS = {f.name: f for f in dataclasses.fields(ts.SimConfig)}


def parse_overrides(items: list[str]) -> dict:
    """``key=value`` strings -> SimConfig keyword arguments (values read as JSON)."""
    out = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or key not in FIELDS:
            raise ValueError(f"{key}: not a SimConfig field; allowed: {', '.join(FIELDS)}")
        if raw.lower() in ("true", "false"):
            value = raw.lower() == "true"
        else:
            try:
                value = json.loads(raw)
            except json.JSONDecodeError:
                value = raw  # a bare string such as dtype=float64
        if isinstance(FIELDS[key].default, float) and type(value) is int:
            value = float(value)
        out[key] = value
    return out


def stored_settings(metadata: dict) -> tuple[dict, list[str]]:
    """The SimConfig fields a robot file stores (all but ``device``), and the keys it stores
    that this version does not know."""
    sim = metadata.get("sim")
    if not isinstance(sim, dict):
        return {}, []
    known = {k: tuple(v) if isinstance(v, list) else v
             for k, v in recorded_settings(sim).items() if k in FIELDS and k != "device"}
    return known, sorted(set(sim) - set(FIELDS))


def file_settings(metadata: dict, overrides: dict,
                  script: str = "simulate") -> tuple[ts.SimConfig, str]:
    """The settings a robot file's robots run with (those it stores, else the defaults;
    ``overrides`` win), and the one line that says where they came from (describe)."""
    stored, unknown = stored_settings(metadata)
    cfg = ts.SimConfig(**{**stored, **overrides})
    return cfg, describe(cfg, stored, overrides, unknown, script)


def describe(cfg: ts.SimConfig, stored: dict, overrides: dict, unknown: list[str],
             script: str = "simulate") -> str:
    """One line: where the settings came from, and those that differ from the defaults."""
    default = dataclasses.asdict(ts.SimConfig())  # (the world as a dict on both sides)
    changed = [f"{k}={v}" for k, v in dataclasses.asdict(cfg).items() if v != default[k]]
    source = "the file's stored settings" if stored else "the defaults (the file stores none)"
    line = f"{script}: {source}"
    if overrides:
        line += ", overridden by " + " ".join(f"{k}={v}" for k, v in overrides.items())
    line += "; not default: " + (" ".join(changed) or "none")
    if unknown:
        line += f"; ignored unknown stored settings: {', '.join(unknown)}"
    return line


def code_note(metadata: dict, cfg: ts.SimConfig, script: str = "simulate") -> str | None:
    """A line for when the file was evaluated by other physics code than this version's
    (its ``physics_code`` differs), else None."""
    recorded, current = metadata.get("physics_code"), physics_code(cfg)
    if not isinstance(recorded, str) or recorded == current:
        return None
    return (f"{script}: note: the file was evaluated by physics code {recorded}, this is "
            f"{current}; the same physics may round differently, and a chaotic "
            "gait's fitness can then move by a percent or more (the torchsoft version that "
            "wrote the file replays it bit for bit)")


def recorded_fitness(metadata: dict, batch: int) -> list[float | None] | None:
    """[B] the fitness the file records for its robots, if it records one per robot."""
    f = metadata.get("fitness")
    values = [f] if isinstance(f, (int, float)) else f
    if not isinstance(values, list) or len(values) != batch:
        return None
    return [float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None
            for v in values]


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else 2
    try:
        overrides = parse_overrides(argv[1:])
        robots, metadata = ts.load_robots_with_metadata(argv[0])
        cfg, source = file_settings(metadata, overrides)
        res = ts.simulate(robots.to(cfg.device), cfg)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(source, file=sys.stderr)
    if (note := code_note(metadata, cfg)) is not None:
        print(note, file=sys.stderr)
    recorded = recorded_fitness(metadata, robots.batch_size)
    for i in range(robots.batch_size):
        fit = float(res.fitness[i])
        row = {
            "robot": i,
            "fitness": fit if math.isfinite(fit) else None,
            "displacement": [None if math.isnan(float(c)) else float(c)
                             for c in res.displacement[i]],
            "diverged": bool(res.diverged[i]),
            "dt": float(res.dt[i]),
            "steps": int(res.steps[i]),
        }
        if recorded is not None:
            row["recorded_fitness"] = recorded[i]
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
