"""scripts/evolve.py end to end: outputs, bad inputs, and a 2x2 multirun (basic launcher)."""

import importlib.util
import json
import signal
import subprocess
import sys
import time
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


def evolve_module():
    spec = importlib.util.spec_from_file_location("evolve_script", ROOT / "scripts" / "evolve.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("override", "expect"), [
    ("protection=both", ["protection", "none", "morph", "control"]),
    ("threshold=1.5", ["threshold", "[0, 1]"]),
    ("threshold=-0.2", ["threshold", "[0, 1]"]),
    ("population=0", ["population", ">= 1"]),
    ("resolution=1", ["resolution", "low", "high", ">= 2"]),
    ("device=tpu", ["device", "cpu", "cuda"]),
    ("sim.dt_fraction=5", ["sim.dt_fraction", "(0, 1]"]),
    ("genome.weight_sigma=-1", ["genome", "weight_sigma"]),
])
def test_bad_input_exits_nonzero_with_one_clear_message(tmp_path, override, expect):
    run_dir = tmp_path / "run"
    res = evolve(override, f"hydra.run.dir={run_dir}")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr + res.stdout
    for word in expect:
        assert word in res.stderr, res.stderr
    assert not run_dir.exists()  # a rejected launch leaves no junk run directory


@pytest.mark.parametrize(("override", "message"), [
    ("genrations=5", "genrations: unknown key; did you mean generations?"),
    ("+genrations=5", "genrations: unknown key; did you mean generations?"),
    ("sim.dtt=0.001", "sim.dtt: unknown key; did you mean sim.dt?"),
    ("+sim.settle=0.1", "sim.settle: unknown key; did you mean sim.settle_time?"),
    ("log.progres=bar", "log.progres: unknown key; did you mean log.progress?"),
    ("zzz=1", "zzz: unknown key; the keys are checkpoint_every, controller, device,"),
])
def test_a_misspelt_key_is_one_line_naming_the_closest_key(tmp_path, override, message):
    run_dir = tmp_path / "run"
    res = evolve(override, f"hydra.run.dir={run_dir}")
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [f"error: {message}"] or \
        res.stderr.startswith(f"error: {message}"), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not run_dir.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["generations=abc"], "generations=abc: Value 'abc' of type 'str' could not be converted "
                          "to Integer"),
    (["population=2.5"], "population=2.5: Value '2.5' of type 'float' could not be converted"),
    (["+experiment=nope"], "experiment=nope: no such experiment config; choose one of "
                           "paper_high, paper_high_neural, paper_low, repro_full, small"),
    (["-m", "+experiment=nope", "seed=1,2"], "experiment=nope: no such experiment config"),
    (["protection=both"], "protection=both: no such protection config; choose one of "
                          "control, morph, none"),
])
def test_hydras_refusals_are_one_line_too(tmp_path, args, message):
    res = evolve(*args, f"hydra.run.dir={tmp_path / 'run'}", f"hydra.sweep.dir={tmp_path / 'm'}")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {message}"), res.stderr
    assert list(tmp_path.iterdir()) == []


def test_valid_overrides_are_not_taken_for_misspelt_keys():
    unknown_key = evolve_module().unknown_key
    assert unknown_key(["+experiment=paper_low", "hydra/launcher=local", "sim.dt=0.001",
                        "+sim.dtype=float64", "genome.weight_sigma=0.3", "log.viewer=web",
                        "seed=range(1,4)", "protection=none,morph", "hydra.run.dir=x",
                        "~threads"]) is None


@pytest.mark.parametrize("flag", [["--help"], ["--cfg", "job"]])
def test_help_and_cfg_show_every_sim_and_genome_default(flag):
    res = evolve(*flag, "sim.cycles=3", "+genome.weight_sigma=0.25")
    assert res.returncode == 0, res.stderr
    assert "???" not in res.stdout
    for line in ("  cycles: 3", "  settle_time: 0.2", "  dtype: float32", "  backend: auto",
                 "  weight_sigma: 0.25", "  node_capacity: 64", "  device: null"):
        assert f"\n{line}\n" in res.stdout, res.stdout


def test_threshold_without_morph_protection_is_warned_about():
    from torchsoft.evolution.settings import EvolveSettings

    ignored = evolve_module().ignored_threshold
    assert ignored(EvolveSettings(protection="none", threshold=0.5)) == (
        "threshold=0.5 only applies to protection=morph; protection=none ignores it")
    assert "protection=control" in ignored(EvolveSettings(protection="control", threshold=0.2))
    assert ignored(EvolveSettings(protection="morph", threshold=0.5)) is None
    assert ignored(EvolveSettings(protection="none", threshold=0.0)) is None
    # a threshold shared by the treatments of a mixed run is used by its morph treatment
    assert ignored(EvolveSettings(treatments=["none", "morph"], threshold=0.2)) is None
    assert ignored(EvolveSettings(treatments=["none", "control"], threshold=0.2)) == (
        "threshold=0.2 only applies to protection=morph; protection=control, none ignores it")


def test_a_diverging_run_warns_then_exits_nonzero(tmp_path):
    # a fixed dt 16x the stability limit: every robot diverges from generation 0
    res = evolve(*TINY, "generations=10", "sim.dt=0.01", f"hydra.run.dir={tmp_path}")
    assert res.returncode == 1
    out = res.stdout + res.stderr
    assert "Traceback" not in out
    assert out.count("WARNING] - generation ") == 5
    assert "none of the 3 new robots could be scored (3 diverged" in out
    assert res.stderr.strip().splitlines()[-1].startswith(
        "error: trial-1: no new robot could be scored for 5 generations in a row")


def test_ctrl_c_prints_one_line_and_the_relaunch_resumes(tmp_path):
    run_dir = tmp_path / "run"
    args = [sys.executable, str(ROOT / "scripts" / "evolve.py"), *TINY, "log.rerun=false",
            f"hydra.run.dir={run_dir}"]
    # SIGINT back to its default in the child: a shell's background job ignores it, and
    # Python keeps an ignored SIGINT ignored
    proc = subprocess.Popen([*args, "generations=100000"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not (run_dir / "checkpoint.pt").is_file() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("interrupted after generation ") and \
        line.endswith("; relaunch the same command to resume from it"), err
    last = int(line.split("last checkpoint at generation ")[1].split(";")[0])
    assert last >= 1
    res = subprocess.run([*args, f"generations={last + 1}"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"resuming from generation {last} " in res.stdout + res.stderr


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
                              "protection", "threshold", "synapses_changed"]
    assert h.num_rows == 3 + 2 * 6
    assert (tmp_path / "champions" / "trial-7-final.npz").is_file()
    assert (tmp_path / "trial-7.rrd").is_file()
    assert (tmp_path / ".hydra" / "config.yaml").is_file()
    assert "generation 2/2" in res.stdout + res.stderr  # plain progress lines off a TTY
    assert "physics beam/vx1" in res.stdout + res.stderr  # which physics the run used


def _files(folder):
    return {p.relative_to(folder): (p.read_bytes(), p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


def test_a_refused_relaunch_changes_nothing_in_the_run_dir(tmp_path):
    run_dir = tmp_path / "run"
    assert evolve(*TINY, "log.rerun=false", f"hydra.run.dir={run_dir}").returncode == 0
    before = _files(run_dir)
    assert Path(".hydra/overrides.yaml") in before
    res = evolve(*TINY, "log.rerun=false", "sim.cycles=2", f"hydra.run.dir={run_dir}")
    assert res.returncode == 2 and "error: sim.cycles: the checkpoint" in res.stderr, res.stderr
    assert _files(run_dir) == before


@pytest.mark.parametrize(("override", "message"), [
    ("population=0", "error: population: must be an int >= 1"),
    ("threads=-1", "error: threads: must be an int >= 0, got -1"),
    ("sim.cycles=0", "error: sim.cycles: must be > 0 to evolve"),
])
def test_a_rejected_launch_names_no_run_dir_and_leaves_no_folders(tmp_path, override, message):
    res = evolve(*TINY, override, cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [res.stderr.strip()] and \
        res.stderr.startswith(message), res.stderr
    assert "run dir" not in res.stdout + res.stderr
    assert list(tmp_path.iterdir()) == []  # no outputs/<date>/ left behind


def test_a_multi_treatment_run_is_named_by_its_treatments_and_says_where_its_best_is(tmp_path):
    import numpy as np

    res = evolve(*TINY, "treatments=[none,morph]", "trials=2", "log.rerun=false", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    (run_dir,) = tmp_path.glob("outputs/*/*")
    assert run_dir.name.endswith("-none+morph-t0-s1"), run_dir.name
    final = {}
    for label in ("none", "morph-t0"):
        for seed in (1, 2):
            with np.load(run_dir / "champions" / f"{label}-trial-{seed}-final.npz") as z:
                final[f"{label}, trial {seed}"] = json.loads(str(z["metadata"]))["fitness"]
    best = max(final, key=final.get)
    done = [line for line in (res.stdout + res.stderr).splitlines() if "] - done: " in line]
    assert len(done) == 1 and f"best fitness {final[best]:.4g} ({best})" in done[0], done


def test_multirun_2x2_with_the_basic_launcher(tmp_path):
    res = evolve("-m", "seed=1,2", "protection=none,morph", *TINY, "log.rerun=false",
                 f"hydra.sweep.dir={tmp_path}")
    assert res.returncode == 0, res.stderr
    runs = sorted(p.parent for p in tmp_path.glob("*/history.parquet"))
    assert sorted(r.name for r in runs) == ["morph-t0-s1-r3", "morph-t0-s2-r3", "none-s1-r3",
                                            "none-s2-r3"]  # a threshold only for morph
    got = {(json.loads((r / "run.json").read_text())["protection"],
            json.loads((r / "run.json").read_text())["seed"]) for r in runs}
    assert got == {("none", 1), ("none", 2), ("morph", 1), ("morph", 2)}
    # Seeds are consistent across treatments: the same initial population.
    def init(protection, seed):
        run = tmp_path / f"{'morph-t0' if protection == 'morph' else protection}-s{seed}-r3"
        t = pq.read_table(run / "history.parquet").to_pydict()
        return [(m, f) for m, f, g in zip(t["morph_id"], t["fitness"], t["generation"],
                                          strict=True) if g == 0]

    assert init("none", 1) == init("morph", 1) != init("morph", 2)


@pytest.mark.slow
def test_multirun_with_the_submitit_local_launcher(tmp_path):
    """The SLURM path's launcher (submitit) on one machine: each sweep point runs as its own
    submitit job and writes the same history as a plain run of the same settings."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    sweep = tmp_path / "sweep"
    res = evolve("-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10",
                 "seed=1,2", *TINY, "log.rerun=false", f"hydra.sweep.dir={sweep}")
    assert res.returncode == 0, res.stderr
    assert "Submitit 'local' sweep output dir" in res.stdout + res.stderr
    jobs = [p for p in (sweep / ".submitit").iterdir() if p.name.isdigit()]
    assert len(jobs) == 2  # one submitit job (a process of its own) per sweep point
    for job in jobs:
        assert any(job.glob("*_result.pkl")), sorted(p.name for p in job.iterdir())
    runs = {json.loads((r / "run.json").read_text())["seed"]: r
            for r in (p.parent for p in sweep.glob("*/history.parquet"))}
    assert sorted(runs) == [1, 2]
    plain = tmp_path / "plain"
    assert evolve("seed=2", *TINY, "log.rerun=false", f"hydra.run.dir={plain}").returncode == 0
    assert pq.read_table(runs[2] / "history.parquet").equals(
        pq.read_table(plain / "history.parquet"))
