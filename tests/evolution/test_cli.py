"""scripts/evolve.py end to end: outputs, bad inputs, and a 2x2 multirun (basic launcher)."""

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parents[2]
# A tiny, fast evaluation: R=3, 3 parents, 2 generations, a very short simulation.
TINY = ["resolution=3", "population=3", "generations=2", "checkpoint_every=1",
        "sim.settle_time=0.02", "sim.cycles=1", "log.progress=lines"]


def evolve(*args, cwd=ROOT):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "evolve.py"), *args],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(("override", "expect"), [
    ("protection=both", ["protection", "none", "morph", "control"]),
    ("threshold=1.5", ["threshold", "[0, 1]"]),
    ("threshold=-0.2", ["threshold", "[0, 1]"]),
    ("population=0", ["population", ">= 1"]),
    ("resolution=1", ["resolution", "low", "high", ">= 2"]),
    ("device=tpu", ["device", "cpu", "cuda"]),
])
def test_bad_input_exits_nonzero_with_one_clear_message(tmp_path, override, expect):
    res = evolve(override, f"hydra.run.dir={tmp_path}")
    assert res.returncode != 0
    assert "Traceback" not in res.stderr + res.stdout
    for word in expect:
        assert word in res.stderr, res.stderr


def test_unreadable_checkpoint_exits_nonzero(tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"\x00garbage")
    res = evolve(*TINY, f"hydra.run.dir={tmp_path}")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "checkpoint:" in res.stderr and "unreadable" in res.stderr


def test_run_writes_every_output(tmp_path):
    res = evolve(*TINY, "seed=7", f"hydra.run.dir={tmp_path}")
    assert res.returncode == 0, res.stderr
    run = json.loads((tmp_path / "run.json").read_text())
    assert (run["protection"], run["resolution"], run["seeds"]) == ("morph", 3, [7])
    h = pq.read_table(tmp_path / "history.parquet")
    assert h.column_names == ["trial", "generation", "id", "parent_id", "morph_id", "mutation",
                              "voxels_changed", "age", "fitness", "diverged", "survived",
                              "protection", "threshold"]
    assert h.num_rows == 3 + 2 * 6
    assert (tmp_path / "champions" / "trial-7-final.npz").is_file()
    assert (tmp_path / "trial-7.rrd").is_file()
    assert (tmp_path / ".hydra" / "config.yaml").is_file()
    assert "generation 2/2" in res.stdout + res.stderr  # plain progress lines off a TTY


def test_multirun_2x2_with_the_basic_launcher(tmp_path):
    res = evolve("-m", "seed=1,2", "protection=none,morph", *TINY, "log.rerun=false",
                 f"hydra.sweep.dir={tmp_path}")
    assert res.returncode == 0, res.stderr
    runs = sorted(p.parent for p in tmp_path.glob("*/history.parquet"))
    assert len(runs) == 4
    got = {(json.loads((r / "run.json").read_text())["protection"],
            json.loads((r / "run.json").read_text())["seed"]) for r in runs}
    assert got == {("none", 1), ("none", 2), ("morph", 1), ("morph", 2)}
    # Seeds are consistent across treatments: the same initial population.
    def init(protection, seed):
        run = tmp_path / f"{protection}-s{seed}-r3-t0.0"
        t = pq.read_table(run / "history.parquet").to_pydict()
        return [(m, f) for m, f, g in zip(t["morph_id"], t["fitness"], t["generation"],
                                          strict=True) if g == 0]

    assert init("none", 1) == init("morph", 1) != init("morph", 2)
