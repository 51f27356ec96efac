"""The compact per-trial, per-generation table: ``generations.csv(.gz)``.

One row per (treatment, seed, generation) holds everything the results tables and the
fitness-over-generations figure read (:class:`~torchsoft.analysis.summary.TreatmentSummary`),
so that they can be redrawn, and batches of seeds pooled, without the run directories.
The rainbow waterfall and the morphology grid need per-individual rows and champion
files, and cannot come from it.

Columns (a count is cumulative: over generations 0 to this one):

    treatment                 the treatment's label, e.g. ``morph t=0 R=5`` (for reading)
    protection                none | morph | control
    threshold                 the morph-protection threshold; empty for other protections
    resolution                the grid edge R
    seed                      the trial's seed
    generation
    best_fitness              the best fitness of this generation (``-inf``: all diverged)
    best_age                  that best individual's recorded age (a tie goes to the
                              smallest id; empty when the best is -inf)
    best_morph_age            its morphological age: generations since its body was made
    overtakes                 lineage morphological overtakes (README "Analysis")
    controller_overtakes      lineage controller overtakes
    best_so_far_morphologies  distinct morphologies that have held the best-so-far
    age0_n                    rows of age 0 with finite fitness in this generation
    age0_mean                 their mean fitness (empty when age0_n is 0)
    age0_m2                   their sum of squared deviations from that mean (empty likewise)

The three age-0 columns are the sufficient statistics of the age-0 fitness regression
(:func:`~torchsoft.analysis.statistics.grouped_linear_trend`). Floats are written in
Python's shortest round-trip form, so reading gives back the same float64 values, and
tables computed from the file equal those computed from the runs. A name ending in
``.gz`` is gzip-compressed (with no timestamp, so the same data gives the same bytes).
About 30 bytes a row compressed: 90 trials x 1000 generations is about 3 MB.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import numpy as np

from torchsoft.analysis.runs import PROTECTIONS, Treatment
from torchsoft.analysis.summary import TreatmentSummary, TrialSummary, combine_trials

KEYS = ("treatment", "protection", "threshold", "resolution", "seed", "generation")
# CSV column -> TrialSummary field, in file order after KEYS.
FIELDS = {
    "best_fitness": "best",
    "best_age": "best_age",
    "best_morph_age": "best_morph_age",
    "overtakes": "morph_overtakes",
    "controller_overtakes": "controller_overtakes",
    "best_so_far_morphologies": "turnover",
    "age0_n": "age0_n",
    "age0_mean": "age0_mean",
    "age0_m2": "age0_m2",
}
COLUMNS = KEYS + tuple(FIELDS)
INTS = {"morph_overtakes", "controller_overtakes", "turnover", "age0_n"}  # else float64
WHOLE = {"best_age", "best_morph_age"}  # floats that hold integers (or NaN)


def write_generations_csv(
    summaries: Mapping[Treatment, TreatmentSummary], path: str | Path
) -> Path:
    """Write every treatment's trials, generation by generation; gzip if ``path`` ends
    in ``.gz``. Rows are sorted by treatment, seed, then generation."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _open_write(path) as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(COLUMNS)
        for t, s in summaries.items():
            gens = [str(g) for g in s.generations.tolist()]
            threshold = "" if t.threshold is None else repr(float(t.threshold))
            key = [t.label, t.protection, threshold, str(t.resolution)]
            for i, seed in enumerate(s.seeds.tolist()):
                cols = [_format(getattr(s, name)[i], name) for name in FIELDS.values()]
                lead = [*key, str(seed)]
                writer.writerows([*lead, g, *row]
                                 for g, *row in zip(gens, *cols, strict=True))
    return path


def read_generations_csv(paths: Iterable[str | Path]) -> dict[Treatment, TreatmentSummary]:
    """Pool one or more ``generations.csv(.gz)`` files into treatment summaries.

    Raises ValueError for a file that is missing or lacks columns, a value that does not
    parse, a generation repeated within a trial, or a (treatment, seed) found in two
    files: batches pooled must hold different seeds.
    """
    trials: dict[Treatment, dict[int, TrialSummary]] = {}
    source: dict[tuple[Treatment, int], Path] = {}
    for raw in paths:
        path = Path(raw)
        if not path.is_file():
            raise ValueError(f"--from-csv: {str(path)!r} does not exist")
        for (t, seed), cols in _read_trials(path).items():
            if (t, seed) in source:
                raise ValueError(f"{t.label}: seed {seed} is in both "
                                 f"{str(source[t, seed])!r} and {str(path)!r}; pooled "
                                 "files must hold different seeds")
            source[t, seed] = path
            trials.setdefault(t, {})[seed] = _trial(t, seed, cols, path)
    if not trials:
        raise ValueError("--from-csv: the files hold no rows")
    return {t: combine_trials(t, trials[t]) for t in sorted(trials)}


def _read_trials(path: Path) -> dict[tuple[Treatment, int], dict[str, list[str]]]:
    """{(treatment, seed): {column: [values in file order]}} of one file."""
    out: dict[tuple[Treatment, int], dict[str, list[str]]] = {}
    treatments: dict[tuple[str, str, str], Treatment] = {}
    with _open_read(path) as f:
        reader = csv.reader(f)
        header = next(reader, None)
        missing = [c for c in COLUMNS if header is None or c not in header]
        if missing:
            raise ValueError(f"{str(path)!r} is not a generations CSV: it lacks columns "
                             f"{missing}")
        index = [header.index(c) for c in COLUMNS]
        for line, row in enumerate(reader, start=2):
            if len(row) != len(header):
                raise ValueError(f"{str(path)!r} line {line}: {len(row)} fields, "
                                 f"expected {len(header)}")
            values = [row[i] for i in index]
            key = tuple(values[1:4])
            t = treatments.get(key)
            if t is None:
                t = treatments[key] = _treatment(*key, where=f"{str(path)!r} line {line}")
            cols = out.setdefault((t, _int(values[4], path, line)),
                                  {c: [] for c in COLUMNS[5:]})
            for c, v in zip(COLUMNS[5:], values[5:], strict=True):
                cols[c].append(v)
    return out


def _trial(t: Treatment, seed: int, cols: dict[str, list[str]], path: Path) -> TrialSummary:
    where = f"{str(path)!r}, {t.label} seed {seed}"
    try:
        gens = np.array(cols["generation"], dtype=np.int64)
        values = {field: np.array([_float(v) for v in cols[column]]) for column, field in
                  FIELDS.items()}
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    order = np.argsort(gens, kind="stable")
    gens = gens[order]
    if np.any(gens[1:] == gens[:-1]):
        g = int(gens[1:][gens[1:] == gens[:-1]][0])
        raise ValueError(f"{where}: generation {g} appears twice")
    for field, v in values.items():
        v = v[order]
        if field in INTS:
            if not np.isfinite(v).all():
                raise ValueError(f"{where}: column of {field} has an empty or non-finite value")
            v = v.astype(np.int64)
        values[field] = v
    return TrialSummary(seed=seed, generations=gens, **values)


def _treatment(protection: str, threshold: str, resolution: str, *, where: str) -> Treatment:
    if protection not in PROTECTIONS:
        raise ValueError(f"{where}: protection must be one of {PROTECTIONS}, "
                         f"got {protection!r}")
    try:
        thr = float(threshold) if protection == "morph" else None
        res = int(resolution)
    except ValueError:
        raise ValueError(f"{where}: cannot read threshold {threshold!r} or resolution "
                         f"{resolution!r}") from None
    return Treatment(protection, thr, res)


def _format(values: np.ndarray, field: str) -> list[str]:
    """One column as strings: integers plainly, floats in shortest round-trip form
    (``str`` of a Python float), NaN as empty."""
    if field in INTS:
        return [str(v) for v in values.tolist()]
    if field in WHOLE:
        return ["" if math.isnan(v) else str(int(v)) for v in values.tolist()]
    return ["" if math.isnan(v) else str(v) for v in values.tolist()]


def _float(v: str) -> float:
    return float(v) if v else math.nan


def _int(v: str, path: Path, line: int) -> int:
    try:
        return int(v)
    except ValueError:
        raise ValueError(f"{str(path)!r} line {line}: seed {v!r} is not an integer") from None


@contextmanager
def _open_write(path: Path) -> Iterator[IO[str]]:
    if path.suffix != ".gz":
        with open(path, "w", newline="") as f:
            yield f
        return
    with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0,
                                               filename="") as z, \
            io.TextIOWrapper(z, encoding="utf-8", newline="") as f:
        yield f


@contextmanager
def _open_read(path: Path) -> Iterator[IO[str]]:
    with open(path, "rb") as raw:
        gz = raw.read(2) == b"\x1f\x8b"  # by content, whatever the name
    opener = gzip.open if gz else open
    with opener(path, "rt", encoding="utf-8", newline="") as f:
        yield f
