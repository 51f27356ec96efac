"""scripts/replay.py re-simulates a saved champion to the fitness the history recorded."""

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import rerun as rr
import torch

import torchsoft as ts
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings

SCRIPT = Path(__file__).parents[2] / "scripts" / "replay.py"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    run_evolution(EvolveSettings(
        seed=5, trials=2, generations=4, population=3, checkpoint_every=2, resolution=3,
        sim={"settle_time": 0.05, "cycles": 1.0},
        log=LogSettings(progress="off", rerun=False)), d)
    return d


def replay(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("overrides", [[], ["trial=6", "generation=2"]])
def test_replayed_fitness_equals_the_history(run_dir, overrides):
    res = replay(run_dir, *overrides)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    table = pq.read_table(run_dir / "history.parquet")
    h = {name: table[name].to_numpy() for name in table.column_names}
    row = ((h["trial"] == out["trial"]) & (h["generation"] == out["generation"])
           & (h["id"] == out["id"]))
    assert row.sum() >= 1
    assert out["fitness"] == float(h["fitness"][row][0]) == out["recorded_fitness"]
    chunks = rr.chunk.RrdReader(out["recording"]).stream().to_chunks()
    paths = {c.entity_path for c in chunks}
    assert {"/gait/body", "/gait/com", "/morphology"} <= paths


def test_replay_names_a_missing_champion(run_dir):
    res = replay(run_dir, "generation=3")
    assert res.returncode == 2 and "gen-000002" in res.stderr
    assert replay(run_dir, "colour=3").returncode == 2


def test_a_diverged_champion_prints_valid_json(tmp_path):
    """-inf is not JSON: the fitness of a robot that diverges is null, with diverged true."""
    (tmp_path / "run.json").write_text(json.dumps({"seeds": [1]}))
    material = torch.ones(1, 2, 2, 2, dtype=torch.long)
    robot = ts.Robots(material=material, phase=torch.zeros(1, 2, 2, 2),
                      frequency=torch.tensor([5.0]))
    sim = {"dt": 0.01, "settle_time": 0.05, "cycles": 1.0}  # dt 16x the stability limit
    assert bool(ts.simulate(robot, ts.SimConfig(**sim)).diverged[0])
    ts.save_robots(tmp_path / "champions" / "trial-1-final.npz", robot, metadata={
        "seed": 1, "generation": 0, "id": 0, "fitness": float("-inf"), "sim": sim})
    res = replay(tmp_path, "--frames", "5")
    assert res.returncode == 0, res.stderr
    line = res.stdout.strip().splitlines()[-1]
    out = json.loads(line, parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert out["fitness"] is None and out["recorded_fitness"] is None
    assert out["diverged"] is True and out["equal"] is True
