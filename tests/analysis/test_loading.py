"""Reading run directories: history files or part directories, run.json or Hydra config."""

from __future__ import annotations

import json

import numpy as np
import pytest

from torchsoft.analysis import find_run_dirs, read_history, read_run_info
from torchsoft.analysis.history import BODY, CONTROL, INIT
from torchsoft.analysis.runs import Treatment, treatment_from_config

from .helpers import as_dicts, overtake_rows
from .synthetic import write_history, write_run_json


def test_history_file_and_part_directory_read_the_same_sorted_rows(tmp_path):
    rows = as_dicts(overtake_rows(), trial=2) + as_dicts(overtake_rows(), trial=1)
    rows[0]["fitness"] = float("nan")  # read as -inf
    rows[1]["diverged"] = True
    one = read_history(write_history(tmp_path / "a.parquet", rows))
    parts = read_history(write_history(tmp_path / "history.parquet", rows, parts=3))
    for name in ("trial", "generation", "id", "morph_id", "mutation", "age", "fitness"):
        a, b = getattr(one, name), getattr(parts, name)
        # ties within a (trial, generation) may come in any order; compare as multisets
        assert sorted(map(tuple, np.stack([one.trial, one.generation, a], 1).tolist())) == \
            sorted(map(tuple, np.stack([parts.trial, parts.generation, b], 1).tolist()))
    assert np.all(np.diff(one.trial) >= 0)
    t1 = one.trial == 1
    assert np.all(np.diff(one.generation[t1]) >= 0)
    assert set(one.mutation.tolist()) == {INIT, BODY, CONTROL}
    assert np.isneginf(one.fitness[one.trial == 2]).sum() == 2
    assert [s for s, _ in one.trial_slices()] == [1, 2]


def test_history_missing_columns_is_a_clear_error(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"trial": [1], "generation": [0]}), tmp_path / "history.parquet")
    with pytest.raises(ValueError, match="lacks columns"):
        read_history(tmp_path)


def test_run_json_is_preferred_and_threshold_only_matters_for_morph(tmp_path):
    write_run_json(tmp_path, "morph", [1, 2], threshold=0.2, resolution=10)
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text("protection: none\nresolution: 5\n")
    info = read_run_info(tmp_path)
    assert info.treatment == Treatment("morph", 0.2, 10)
    assert info.seeds == (1, 2) and info.source == "run.json"
    assert treatment_from_config({"protection": "none", "threshold": 0.3, "resolution": 5}) \
        == Treatment("none", None, 5)


def test_hydra_config_fallback_reads_nested_groups(tmp_path):
    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text(
        "protection:\n  name: morph\n  threshold: 0.1\nresolution:\n  name: high\n  size: 10\n"
        "seed: 4\n"
    )
    info = read_run_info(tmp_path)
    assert info.treatment == Treatment("morph", 0.1, 10)
    assert info.seeds == (4,)
    assert treatment_from_config({"protection": "Control", "resolution": "low"}) == \
        Treatment("control", None, 5)
    nested = {"protection": {"name": "morph"}, "evo": {"threshold": 0.3},
              "body": {"resolution": 7}}
    assert treatment_from_config(nested) == Treatment("morph", 0.3, 7)
    with pytest.raises(ValueError, match="resolution"):
        treatment_from_config({"protection": "none"})
    with pytest.raises(ValueError, match="protection must be"):
        treatment_from_config({"protection": "other", "resolution": 5})


def test_find_run_dirs_in_a_multirun(tmp_path):
    for i in range(3):
        d = tmp_path / "multi" / str(i)
        write_run_json(d, "none", [i])
        write_history(d / "history.parquet", as_dicts(overtake_rows()), parts=2 if i else 1)
    (tmp_path / "multi" / "multirun.yaml").write_text("{}")
    found = find_run_dirs([tmp_path / "multi"])
    assert [p.name for p in found] == ["0", "1", "2"]
    assert find_run_dirs([found[1]]) == [found[1]]
    assert find_run_dirs([tmp_path / "multi", found[0]]) == found  # no duplicates
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no history"):
        find_run_dirs([tmp_path / "empty"])
    with pytest.raises(ValueError, match="does not exist"):
        find_run_dirs([tmp_path / "missing"])
    assert json.loads((found[0] / "run.json").read_text())["seeds"] == [0]


def test_unmerged_run_reads_committed_parts_and_skips_the_open_one(tmp_path):
    run = tmp_path / "multi" / "0"
    write_run_json(run, "morph", [1])
    rows = as_dicts(overtake_rows())
    write_history(run / "history", rows, parts=2)
    (run / "history" / "part-000002.tmp").write_bytes(b"half-written")
    assert find_run_dirs([tmp_path / "multi"]) == [run]
    info = read_run_info(run)
    assert info.history == run / "history"
    assert len(read_history(info.history)) == len(rows)
    assert len(read_history(run)) == len(rows)
