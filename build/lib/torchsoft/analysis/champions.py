"""Champion robots: the saved bodies that the morphology-grid figure draws.

The history holds only a hash of each body, so the grid of best morphologies needs the
robots themselves. A run directory may hold any number of robot files (the format of
:mod:`torchsoft.physics.robot_file`, read here with plain NumPy) under::

    champions/*.npz     arrays material uint8 [B, X, Y, Z] (and phase, frequency, ...)
                        metadata: a JSON object with, per robot,
                          trial       int    the trial's seed   (alias: "seed")
                          generation  int    when it was the trial's best
                          fitness     float  its fitness        (optional)
                          protection  str    its treatment's protection (optional)
                          threshold   float  its treatment's threshold  (optional)
                          resolution  int    the grid edge R            (optional)

Each of these keys may be a scalar (B == 1, or the same for every robot) or a list of
B values. A file with B robots yields B champions. The champion of a trial at
generation g is its saved robot with the largest generation <= g (the highest fitness
among ties), so saving a robot whenever the trial's best-so-far changes is enough. A run
of several treatments holds one champion per treatment for each seed, told apart by their
protection and threshold (:meth:`Champion.belongs_to`).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from torchsoft.analysis.runs import CHAMPIONS_DIR, Treatment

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
        protection, threshold, resolution: its treatment, as the file recorded it (None
            where it did not).
    """

    trial: int
    generation: int
    fitness: float
    material: np.ndarray
    path: Path
    protection: str | None = None
    threshold: float | None = None
    resolution: int | None = None

    def belongs_to(self, treatment: Treatment) -> bool:
        """Whether this champion was evolved under ``treatment``. A file that does not
        record a field does not rule the treatment out on that field."""
        if self.protection is not None and self.protection != treatment.protection:
            return False
        if self.resolution is not None and self.resolution != treatment.resolution:
            return False
        if (treatment.threshold is not None and self.threshold is not None
                and not np.isclose(self.threshold, treatment.threshold)):
            return False
        return True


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
    protection = _per_robot(meta, ("protection",), b, required=False, missing=None)
    threshold = _per_robot(meta, ("threshold",), b, required=False, missing=None)
    resolution = _per_robot(meta, ("resolution",), b, required=False, missing=None)
    return [
        Champion(int(trial[i]), int(generation[i]), float(fitness[i]), material[i], path,
                 None if protection[i] is None else str(protection[i]),
                 None if threshold[i] is None else float(threshold[i]),
                 None if resolution[i] is None else int(resolution[i]))
        for i in range(b)
    ]


def champion_at(champions: Iterable[Champion], trial: int, generation: int,
                treatment: Treatment | None = None) -> Champion | None:
    """The champion of ``trial`` at ``generation``: its latest saved robot not after it,
    among those of ``treatment`` when given (a run of several treatments holds each
    seed once per treatment, so a figure of one treatment must name it)."""
    best: Champion | None = None
    for c in champions:
        if c.trial != trial or c.generation > generation:
            continue
        if treatment is not None and not c.belongs_to(treatment):
            continue
        if best is None or (c.generation, c.fitness) > (best.generation, best.fitness):
            best = c
    return best


def _per_robot(meta: dict[str, Any], keys: tuple[str, ...], b: int, *, required: bool,
               missing: Any = float("nan")) -> list:
    for key in keys:
        if key in meta:
            value = meta[key]
            values = list(value) if isinstance(value, list | tuple) else [value] * b
            if len(values) != b:
                raise ValueError(f"metadata {key!r} has {len(values)} values for {b} robots")
            return [missing if v is None else v for v in values]
    if required:
        raise ValueError(f"metadata lacks {' or '.join(map(repr, keys))}")
    return [missing] * b
