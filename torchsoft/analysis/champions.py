"""Champion robots: the saved bodies that the morphology-grid figure draws.

The history holds only a hash of each body, so the grid of best morphologies needs the
robots themselves. A run directory may hold any number of robot files (the format of
:mod:`torchsoft.physics.robot_file`, read here with plain NumPy) under::

    champions/*.npz     arrays material uint8 [B, X, Y, Z] (and phase, frequency, ...)
                        metadata: a JSON object with, per robot,
                          trial       int    the trial's seed   (alias: "seed")
                          generation  int    when it was the trial's best
                          fitness     float  its fitness        (optional)

Each of these keys may be a scalar (B == 1, or the same for every robot) or a list of
B values. A file with B robots yields B champions. The champion of a trial at
generation g is its saved robot with the largest generation <= g (the highest fitness
among ties), so saving a robot whenever the trial's best-so-far changes is enough.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from torchsoft.analysis.runs import CHAMPIONS_DIR

ROBOT_FORMAT = "torchsoft-robots"  # torchsoft.physics.robot_file.FORMAT


@dataclass(frozen=True, slots=True)
class Champion:
    """One saved best robot.

    Fields:
        trial: the trial's seed.
        generation: the generation it was saved at.
        fitness: its recorded fitness (NaN if the file did not say).
        material: [X, Y, Z] uint8, 0 empty, 1 passive, 2 muscle, 3 hard.
        path: the file it came from.
    """

    trial: int
    generation: int
    fitness: float
    material: np.ndarray
    path: Path


def read_champions(run_dirs: Iterable[str | Path]) -> list[Champion]:
    """Every champion under ``<run_dir>/champions/*.npz``; unreadable files are skipped
    with a warning that says why."""
    found: list[Champion] = []
    for run_dir in run_dirs:
        for path in sorted(Path(run_dir, CHAMPIONS_DIR).glob("*.npz")):
            try:
                found.extend(read_champion_file(path))
            except ValueError as err:
                warnings.warn(f"skipped champion file {str(path)!r}: {err}", stacklevel=2)
    return found


def read_champion_file(path: str | Path) -> list[Champion]:
    """The champions of one robot file (see the module docstring for its keys)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if "format" in z.files and str(z["format"]) != ROBOT_FORMAT:
                raise ValueError(f"format is {str(z['format'])!r}, not {ROBOT_FORMAT!r}")
            if "material" not in z.files:
                raise ValueError("no 'material' array")
            material = np.asarray(z["material"], dtype=np.uint8)
            meta = json.loads(str(z["metadata"])) if "metadata" in z.files else {}
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(str(err)) from err
    if material.ndim == 3:
        material = material[None]
    if material.ndim != 4:
        raise ValueError(f"material must be [B, X, Y, Z], got shape {material.shape}")
    if not isinstance(meta, dict):
        raise ValueError("metadata is not a JSON object")
    b = len(material)
    trial = _per_robot(meta, ("trial", "seed"), b, required=True)
    generation = _per_robot(meta, ("generation",), b, required=True)
    fitness = _per_robot(meta, ("fitness",), b, required=False)
    return [
        Champion(int(trial[i]), int(generation[i]), float(fitness[i]), material[i], path)
        for i in range(b)
    ]


def champion_at(champions: Iterable[Champion], trial: int, generation: int) -> Champion | None:
    """The champion of ``trial`` at ``generation``: its latest saved robot not after it."""
    best: Champion | None = None
    for c in champions:
        if c.trial != trial or c.generation > generation:
            continue
        if best is None or (c.generation, c.fitness) > (best.generation, best.fitness):
            best = c
    return best


def _per_robot(meta: dict[str, Any], keys: tuple[str, ...], b: int, *, required: bool) -> list:
    for key in keys:
        if key in meta:
            value = meta[key]
            values = list(value) if isinstance(value, list | tuple) else [value] * b
            if len(values) != b:
                raise ValueError(f"metadata {key!r} has {len(values)} values for {b} robots")
            return [float("nan") if v is None else v for v in values]
    if required:
        raise ValueError(f"metadata lacks {' or '.join(map(repr, keys))}")
    return [float("nan")] * b
