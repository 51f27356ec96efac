"""The run history: one Parquet row per individual per generation (the history, README "Outputs").

Rows stream into numbered part files under ``history/``. A part is closed, fsynced and
renamed into place only at a checkpoint, so the parts on disk always cover exactly the
generations the latest checkpoint has seen; on resume, parts the checkpoint does not
know about are deleted. When the run ends the parts are streamed, row group by row
group, into the single file ``history.parquet``. No step holds more than one row group
(``rows_per_group`` rows) in memory.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from torchsoft.durable import seal

SCHEMA = pa.schema([
    ("trial", pa.int64()),
    ("generation", pa.int64()),
    ("id", pa.int64()),
    ("parent_id", pa.int64()),
    ("morph_id", pa.int64()),
    ("mutation", pa.string()),
    ("voxels_changed", pa.int64()),
    ("age", pa.int64()),
    ("fitness", pa.float64()),
    ("diverged", pa.bool_()),
    ("survived", pa.bool_()),
    ("protection", pa.string()),  # the trial's treatment (a run may hold several)
    ("threshold", pa.float64()),
    # controller 'neural': synapse entries a controller child changed (0 otherwise)
    ("synapses_changed", pa.int64()),
])


OPTIONAL = ("synapses_changed",)  # columns a writer may leave out (zeros)


def _conform(table: pa.Table) -> pa.Table:
    """A part written before a column existed, with that column as zeros."""
    for field in SCHEMA:
        if field.name not in table.schema.names:
            table = table.append_column(field, pa.array(np.zeros(table.num_rows, np.int64),
                                                        field.type))
    return table.select(SCHEMA.names)


class HistoryWriter:
    """Append history columns; commit a part at each checkpoint; merge at the end.

    Args:
        run_dir: the run directory; parts go to ``run_dir/history/``.
        rows_per_group: rows buffered before a Parquet row group is written.
    """

    def __init__(self, run_dir: str | os.PathLike, rows_per_group: int = 65536) -> None:
        self.run_dir = Path(run_dir)
        self.parts_dir = self.run_dir / "history"
        self.path = self.run_dir / "history.parquet"
        self.rows_per_group = rows_per_group
        self.parts = 0
        self._buffer: list[pa.RecordBatch] = []
        self._buffered = 0
        self._writer: pq.ParquetWriter | None = None

    def _part(self, k: int) -> Path:
        return self.parts_dir / f"part-{k:06d}.parquet"

    def resume(self, parts: int) -> None:
        """Keep the first ``parts`` committed parts; delete anything written after them."""
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        for path in self.parts_dir.iterdir():
            stem = path.name.removeprefix("part-").split(".")[0]
            if not path.name.endswith(".parquet") or not stem.isdigit() or int(stem) >= parts:
                path.unlink()
        missing = [k for k in range(parts) if not self._part(k).is_file()]
        if missing:
            raise ValueError(f"checkpoint: history part {missing[0]} of {parts} is missing in "
                             f"{self.parts_dir}; the run directory cannot be resumed")
        self.parts = parts

    def reopened(self) -> bool:
        """Whether a merged history has been turned back into part 0 (see reopen)."""
        return self._part(0).is_file()

    def reopen(self) -> None:
        """Copy the merged ``history.parquet`` back into committed part 0, so that a
        finished run can be extended. The merged file stays until the next merge
        replaces it; a crash mid-copy leaves only a temp file, and reopening again is safe.
        """
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        tmp = self._part(0).with_suffix(".tmp")
        shutil.copyfile(self.path, tmp)
        seal(tmp, self._part(0))

    def committed_parts(self) -> list[Path]:
        """The committed part files, in generation order."""
        return [self._part(k) for k in range(self.parts)]

    def append(self, columns: dict[str, np.ndarray]) -> None:
        rows = len(columns["id"])
        batch = pa.RecordBatch.from_arrays(
            [pa.array(columns[f.name] if f.name in columns or f.name not in OPTIONAL
                      else np.zeros(rows, np.int64), f.type) for f in SCHEMA], schema=SCHEMA)
        self._buffer.append(batch)
        self._buffered += batch.num_rows
        if self._buffered >= self.rows_per_group:
            self._flush()

    def _flush(self) -> None:
        if not self._buffer:
            return
        if self._writer is None:
            self.parts_dir.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self._part(self.parts).with_suffix(".tmp"), SCHEMA)
        self._writer.write_table(pa.Table.from_batches(self._buffer, SCHEMA))
        self._buffer, self._buffered = [], 0

    def commit(self) -> int:
        """Close the open part durably; returns how many parts are committed."""
        self._flush()
        if self._writer is None:
            return self.parts
        self._writer.close()
        self._writer = None
        seal(self._part(self.parts).with_suffix(".tmp"), self._part(self.parts))
        self.parts += 1
        return self.parts

    def merge(self) -> Path:
        """Stream the committed parts into ``history.parquet`` (atomic), then drop the parts."""
        self.commit()
        tmp = self.path.with_suffix(".parquet.tmp")
        with pq.ParquetWriter(tmp, SCHEMA) as writer:
            for k in range(self.parts):
                part = pq.ParquetFile(self._part(k))
                for i in range(part.num_row_groups):
                    writer.write_table(_conform(part.read_row_group(i)))
        seal(tmp, self.path)
        for k in range(self.parts):
            self._part(k).unlink()
        self.parts_dir.rmdir()
        return self.path

    def close(self) -> None:
        """Abandon the open, uncommitted part (it is rewritten on resume)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
