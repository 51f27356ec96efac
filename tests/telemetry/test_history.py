"""History parts: commit, resume (drop uncommitted rows), merge into history.parquet."""

import numpy as np
import pyarrow.parquet as pq

from torchsoft.telemetry import SCHEMA, HistoryWriter


def _columns(generation, rows=4):
    return {
        "trial": np.full(rows, 3), "generation": np.full(rows, generation),
        "id": np.arange(rows), "parent_id": np.full(rows, -1), "morph_id": np.arange(rows) * 7,
        "mutation": np.array(["init", "body", "control", "body"])[:rows],
        "voxels_changed": np.zeros(rows, np.int64), "age": np.zeros(rows, np.int64),
        "fitness": np.linspace(0, 1, rows), "diverged": np.zeros(rows, bool),
        "survived": np.ones(rows, bool), "protection": np.full(rows, "morph", dtype=object),
        "threshold": np.zeros(rows),
    }


def test_resume_drops_uncommitted_rows_and_merge_streams_parts(tmp_path):
    w = HistoryWriter(tmp_path, rows_per_group=5)
    w.resume(0)
    for g in range(3):
        w.append(_columns(g))
    assert w.commit() == 1
    w.append(_columns(3))
    w.append(_columns(4))
    assert w.commit() == 2
    w.append(_columns(5))  # flushed to a .tmp part (rows_per_group), never committed
    w.append(_columns(6))
    w.close()
    # A crash after the first checkpoint: part 1 and the open part are dropped.
    w = HistoryWriter(tmp_path, rows_per_group=5)
    w.resume(1)
    assert sorted(p.name for p in (tmp_path / "history").iterdir()) == ["part-000000.parquet"]
    for g in (3, 4):
        w.append(_columns(g))
    w.merge()
    table = pq.read_table(tmp_path / "history.parquet")
    assert table.schema.equals(SCHEMA)
    assert table.column("generation").to_pylist() == [g for g in range(5) for _ in range(4)]
    assert not (tmp_path / "history").exists()
