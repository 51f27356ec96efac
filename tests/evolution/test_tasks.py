"""Tasks through evolution: `evolve.py task=climb_steps` runs, records its task, replays to
the recorded fitness and resumes bit for bit; every conf/task/ config composes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import rerun as rr
import yaml

import torchsoft as ts
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings

ROOT = Path(__file__).parents[2]
TASKS = sorted(p.stem for p in (ROOT / "conf" / "task").glob("*.yaml"))
TINY = ["resolution=3", "population=3", "generations=3", "checkpoint_every=1",
        "sim.settle_time=0.05", "sim.cycles=1.0", "log.gait_every=2", "threads=1",
        "log.progress=off"]


def evolve(run_dir: Path, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "evolve.py"), *TINY,
                           *overrides, f"hydra.run.dir={run_dir}"], capture_output=True,
                          text=True, timeout=600, cwd=ROOT)


def test_the_task_group_holds_the_tasks_the_readme_names():
    assert {"flat", "climb_steps", "rough_walk", "jump", "slope"} <= set(TASKS)


@pytest.mark.parametrize("task", TASKS)
def test_every_task_composes_into_a_valid_simconfig(task):
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "evolve.py"), f"task={task}",
                          "--cfg", "job", "--resolve"], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    job = yaml.safe_load(out.stdout)
    sim = ts.SimConfig(**{k: v for k, v in job["sim"].items() if k != "device"})
    assert job["task"] == task
    assert (task == "flat") == (sim.world.flat and sim.fitness == "xy"
                                and sim.friction == "preset")


def test_climb_steps_runs_records_replays_and_resumes(tmp_path):
    run = tmp_path / "climb"
    res = evolve(run, "task=climb_steps")
    assert res.returncode == 0, res.stderr
    meta = json.loads((run / "run.json").read_text())
    assert meta["task"] == "climb_steps" and meta["fitness"] == "climb"
    assert meta["sim"]["world"]["kind"] == "steps" and meta["sim"]["friction"] == "stick_slip"
    assert "steps of rise 0.5 L" in meta["world"]
    champion = sorted((run / "champions").glob("*.npz"))[-1]
    _, saved = ts.load_robots_with_metadata(champion)
    assert saved["task"] == "climb_steps" and saved["sim"]["world"]["kind"] == "steps"
    # the champion file carries the world; replay scores it on the steps, as recorded
    rep = subprocess.run([sys.executable, str(ROOT / "scripts" / "replay.py"), str(run)],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert rep.returncode == 0, rep.stderr
    out = json.loads(rep.stdout.strip().splitlines()[-1])
    assert out["equal"] and out["fitness"] == out["recorded_fitness"]
    paths = {c.entity_path for c in rr.chunk.RrdReader(out["recording"]).stream().to_chunks()}
    assert "/gait/ground" in paths  # the steps drawn under the replayed gait
    recorded = {c.entity_path for c in rr.chunk.RrdReader(run / "trial-1.rrd").stream()
                .to_chunks()}
    assert any(p.endswith("/ground") for p in recorded)
    # resumed to more generations it equals a run that went there at once
    assert evolve(run, "task=climb_steps", "generations=5").returncode == 0
    once = tmp_path / "once"
    assert evolve(once, "task=climb_steps", "generations=5").returncode == 0
    assert pq.read_table(run / "history.parquet").equals(pq.read_table(once / "history.parquet"))
    # and a relaunch with another task is refused, naming the key
    other = evolve(run, "task=jump", "generations=6")
    assert other.returncode == 2, other.stderr
    assert "task: the checkpoint" in other.stderr and "task='climb_steps'" in other.stderr


def test_a_custom_fitness_by_name_evolves(tmp_path):
    """sim.fitness=module:function through the library (a module on the path)."""
    run_evolution(EvolveSettings(
        seed=2, trials=1, generations=2, population=3, checkpoint_every=1, resolution=3,
        sim={"settle_time": 0.05, "cycles": 1.0,
             "fitness": "tests.physics.test_fitness:air_time"},
        log=LogSettings(progress="off", rerun=False)), tmp_path)
    fitness = pq.read_table(tmp_path / "history.parquet")["fitness"].to_numpy()
    assert (fitness >= 0).all()
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["fitness"] == "tests.physics.test_fitness:air_time"
