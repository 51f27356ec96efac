"""Reading a run's history: the per-individual, per-generation Parquet table.

``history.parquet`` (a file, or a directory of part files; any number of row groups)
holds one row per individual per generation that took part in selection, that is that
generation's parents and children:

    trial          int      the trial's seed
    generation     int
    id             int64    unique within a trial
    parent_id      int64    -1 for the initial population
    morph_id       int64    a hash of the voxel labels
    mutation       string   "init" | "body" | "control": what made this individual
    voxels_changed int      (not read here)
    age            int
    fitness        float    -inf when diverged
    diverged       bool
    survived       bool     (not read here)

Only the columns analysis needs are read, batch by batch through ``pyarrow.dataset``,
into compact NumPy arrays; rows are then sorted by (trial, generation), so that each
trial is one contiguous slice. Diverged rows and NaN fitness read as ``-inf``: they can
never be a best.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds

MUTATIONS = ("init", "body", "control")
INIT, BODY, CONTROL = 0, 1, 2
COLUMNS = ("trial", "generation", "id", "parent_id", "morph_id", "mutation", "age", "fitness")

_DTYPES = {
    "trial": np.int64,
    "generation": np.int32,
    "id": np.int64,
    "parent_id": np.int64,
    "morph_id": np.int64,
    "age": np.int32,
    "fitness": np.float64,
}


@dataclass(frozen=True, slots=True)
class History:
    """A run's history as NumPy columns, sorted by (trial, generation); R rows.

    Fields:
        trial: [R] int64 seed.
        generation: [R] int32.
        id: [R] int64, unique within a trial.
        parent_id: [R] int64, -1 for the initial population.
        morph_id: [R] int64 morphology hash.
        mutation: [R] int8, INIT / BODY / CONTROL (-1 for an unknown string).
        age: [R] int32.
        fitness: [R] float64; -inf for diverged individuals.
    """

    trial: np.ndarray
    generation: np.ndarray
    id: np.ndarray
    parent_id: np.ndarray
    morph_id: np.ndarray
    mutation: np.ndarray
    age: np.ndarray
    fitness: np.ndarray

    def __len__(self) -> int:
        return len(self.trial)

    @property
    def trials(self) -> np.ndarray:
        """[T] the distinct trial seeds, ascending."""
        return np.unique(self.trial)

    def trial_slices(self) -> Iterator[tuple[int, History]]:
        """Yield (seed, that trial's rows) for each trial, as views (no copies)."""
        seeds, starts = np.unique(self.trial, return_index=True)
        ends = np.append(starts[1:], len(self.trial))
        for seed, a, b in zip(seeds, starts, ends, strict=True):
            yield int(seed), self.select(slice(int(a), int(b)))

    def select(self, index: slice | np.ndarray) -> History:
        return History(**{name: getattr(self, name)[index] for name in COLUMNS})


def read_history(path: str | Path, *, batch_size: int = 1 << 20,
                 protection: str | None = None, threshold: float | None = None) -> History:
    """Read the columns analysis needs from ``history.parquet`` (file or directory).

    Args:
        path: the ``history.parquet`` file or directory of ``*.parquet`` parts, or the
            run directory holding it (or, for an unmerged run, its ``history/`` parts).
        batch_size: rows per streamed record batch.
        protection: keep only the rows of this protection (a run of several treatments
            has ``protection`` and ``threshold`` columns); None keeps every row.
        threshold: with ``protection``, keep only the rows of this threshold too.
    """
    path = Path(path)
    if path.is_dir() and (path / "history.parquet").exists():
        path = path / "history.parquet"
    elif path.is_dir() and (path / "history").is_dir():
        path = path / "history"
    if not path.exists():
        raise ValueError(f"analysis: {str(path)!r} does not exist")
    if path.is_dir():  # only finished parts: a writer's open part ends in .tmp
        files = sorted(str(p) for p in path.glob("*.parquet") if p.is_file())
        if not files:
            raise ValueError(f"analysis: {str(path)!r} holds no .parquet files")
        dataset = ds.dataset(files, format="parquet")
    else:
        dataset = ds.dataset(str(path), format="parquet")
    names = set(dataset.schema.names)
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise ValueError(f"analysis: {str(path)!r} lacks columns {missing}")
    read = list(COLUMNS) + (["diverged"] if "diverged" in names else [])
    where = None
    if protection is not None:
        wanted = [c for c in ("protection", "threshold") if c not in names]
        if wanted:
            raise ValueError(f"analysis: {str(path)!r} lacks columns {wanted} to split by "
                             "treatment")
        where = ds.field("protection") == protection
        if threshold is not None:
            where = where & (ds.field("threshold") == float(threshold))
    n = dataset.count_rows(filter=where)
    if n == 0:
        raise ValueError(f"analysis: {str(path)!r} holds no rows")
    # Filled batch by batch: no list of chunks to concatenate, so no second copy.
    cols = {c: np.empty(n, dtype=np.int8 if c == "mutation" else _DTYPES[c]) for c in COLUMNS}
    at = 0
    # Little read-ahead: it bounds Arrow's buffers (and is no slower on few cores).
    batches = dataset.to_batches(
        columns=read, filter=where, batch_size=batch_size, batch_readahead=2,
        fragment_readahead=1,
    )
    for batch in batches:
        rows = slice(at, at + batch.num_rows)
        for name in COLUMNS:
            col = batch.column(name)
            if name == "mutation":
                cols[name][rows] = _mutation_codes(col)
            else:
                cols[name][rows] = _numpy(col, _DTYPES[name])
        if "diverged" in batch.schema.names:
            cols["fitness"][rows][_numpy(batch.column("diverged"), np.bool_)] = -np.inf
        at += batch.num_rows
    if at != n:
        raise ValueError(f"analysis: {str(path)!r} changed while being read")
    cols["fitness"][np.isnan(cols["fitness"])] = -np.inf
    order = np.lexsort((cols["generation"], cols["trial"]))
    if np.any(order[1:] < order[:-1]):
        for name in COLUMNS:  # one column at a time bounds the extra memory
            cols[name] = cols[name][order]
    del order
    return History(**cols)


def _numpy(col: pa.Array, dtype: type) -> np.ndarray:
    if col.null_count:
        raise ValueError(f"analysis: history column of type {col.type} has nulls")
    return np.asarray(col.to_numpy(zero_copy_only=False), dtype=dtype)


def _mutation_codes(col: pa.Array) -> np.ndarray:
    if pa.types.is_dictionary(col.type):  # decode the few dictionary words, not every row
        words = _mutation_codes(col.dictionary)
        return words[_numpy(col.indices, np.int64)]
    codes = pc.index_in(col, value_set=pa.array(MUTATIONS, type=col.type))
    return np.asarray(codes.fill_null(-1).to_numpy(zero_copy_only=False), dtype=np.int8)
