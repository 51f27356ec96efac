"""A run killed with SIGKILL at arbitrary moments and relaunched equals an uninterrupted run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from torchsoft.evolution.checkpoint import load_checkpoint
from torchsoft.evolution.run import run_evolution

CONFTEST = Path(__file__).with_name("conftest.py")
DRIVER = f"""
import importlib.util, sys, torch
torch.set_num_threads(1)
spec = importlib.util.spec_from_file_location("evo_conftest", {str(CONFTEST)!r})
m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)
from torchsoft.evolution.run import run_evolution
s = m.tiny(trials=2, generations=int(sys.argv[2]), checkpoint_every=3)
run_evolution(s, sys.argv[1], evaluate=m.toy_fitness)
"""


def _launch(run_dir, generations):
    return subprocess.Popen([sys.executable, "-c", DRIVER, str(run_dir), str(generations)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _champions(run_dir):
    return {p.name: np.load(p)["material"].tobytes() for p in (run_dir / "champions").iterdir()}


def _checkpoint_generation(run_dir):
    state = load_checkpoint(run_dir)  # atomic: never a torn file
    return -1 if state is None else state["generation"]


@pytest.mark.slow
def test_sigkill_at_any_moment_then_resume_equals_uninterrupted(tmp_path, settings, history,
                                                                toy):
    generations = 30
    reference = tmp_path / "reference"
    run_evolution(settings(trials=2, generations=generations, checkpoint_every=3), reference,
                  evaluate=toy)
    killed = tmp_path / "killed"
    rng = np.random.default_rng(0)
    kills = 0
    proc = _launch(killed, generations)
    time.sleep(rng.uniform(0.5, 2.0))  # the first kill lands during start-up
    while proc.poll() is None and kills < 6:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
        seen = _checkpoint_generation(killed)
        proc = _launch(killed, generations)
        # Then kill at a random moment after the next checkpoint: mid-generation, mid-write.
        deadline = time.monotonic() + 60
        while proc.poll() is None and _checkpoint_generation(killed) <= seen:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 0.5))
    assert proc.wait(timeout=120) == 0, proc.stderr.read().decode()
    assert kills >= 3, kills
    assert history(killed) == history(reference)
    assert _champions(killed) == _champions(reference)
    assert not list(killed.rglob("*.tmp"))


def test_resume_from_a_checkpoint_equals_uninterrupted(tmp_path, settings, history, toy):
    reference = tmp_path / "reference"
    run_evolution(settings(generations=6, checkpoint_every=2), reference, evaluate=toy)
    # Stop after generation 4's checkpoint, as a crash would, with half a part written.
    part = tmp_path / "part"
    run_evolution(settings(generations=4, checkpoint_every=2), part, evaluate=toy)
    state = load_checkpoint(part)
    assert state["generation"] == 4
    (part / "history.parquet").unlink()  # not written by a crashed run
    (part / "history").mkdir()
    (part / "history" / "part-000009.parquet.tmp").write_bytes(b"torn")
    # Parts of the first run were merged away; rebuild them from the reference prefix.
    import pyarrow as pa
    import pyarrow.parquet as pq

    ref = pq.read_table(reference / "history.parquet")
    upto4 = ref.filter(pa.compute.less_equal(ref["generation"], 4))
    pq.write_table(upto4, part / "history" / "part-000000.parquet")
    state["history_parts"] = 1
    from torchsoft.evolution.checkpoint import save_checkpoint

    save_checkpoint(part, {k: v for k, v in state.items() if k not in ("format", "version")})
    summary = run_evolution(settings(generations=6, checkpoint_every=2), part, evaluate=toy)
    assert summary.resumed_from == 4
    assert history(part) == history(reference)


def test_relaunching_a_finished_run_changes_nothing(tmp_path, settings, history, toy):
    run_evolution(settings(), tmp_path, evaluate=toy)
    before = history(tmp_path)
    summary = run_evolution(settings(), tmp_path, evaluate=toy)
    assert summary.evaluations == 0 and history(tmp_path) == before


def test_a_finished_run_relaunched_with_more_generations_extends_exactly(tmp_path, settings,
                                                                        history, toy):
    reference = tmp_path / "reference"
    run_evolution(settings(generations=9, checkpoint_every=2), reference, evaluate=toy)
    extended = tmp_path / "extended"
    run_evolution(settings(generations=5, checkpoint_every=2), extended, evaluate=toy)
    summary = run_evolution(settings(generations=9, checkpoint_every=2), extended, evaluate=toy)
    assert summary.resumed_from == 5 and summary.generations == 9
    assert history(extended) == history(reference)
    assert _champions(extended) == _champions(reference)
    assert not (extended / "history").exists()


def test_an_extension_interrupted_before_its_history_was_reopened_completes(
        tmp_path, settings, history, toy):
    # The state a crash leaves between the two steps of reopening a finished run: the
    # checkpoint already says one history part, the part is not there yet.
    reference = tmp_path / "reference"
    run_evolution(settings(generations=7), reference, evaluate=toy)
    run_dir = tmp_path / "run"
    run_evolution(settings(generations=4), run_dir, evaluate=toy)
    from torchsoft.evolution.checkpoint import save_checkpoint

    state = load_checkpoint(run_dir)
    state["history_parts"] = 1
    save_checkpoint(run_dir, state)
    (run_dir / "history").mkdir()
    (run_dir / "history" / "part-000000.tmp").write_bytes(b"torn copy")
    run_evolution(settings(generations=7), run_dir, evaluate=toy)
    assert history(run_dir) == history(reference)


def test_resume_with_other_settings_names_the_key(tmp_path, settings, toy):
    run_evolution(settings(generations=2), tmp_path, evaluate=toy)
    with pytest.raises(ValueError, match="treatments: the checkpoint"):
        run_evolution(settings(generations=4, protection="none"), tmp_path, evaluate=toy)


def test_resume_with_another_physics_model_names_sim_model(tmp_path, settings, toy):
    run_evolution(settings(generations=2), tmp_path, evaluate=toy)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["model"] == run["sim"]["model"] == "beam"  # the default
    with pytest.raises(ValueError, match="^sim.model: the checkpoint .* sim.model='beam'"):
        run_evolution(settings(generations=4, sim={"model": "lattice"}), tmp_path, evaluate=toy)


def test_resume_with_another_genome_setting_names_the_field_in_one_short_line(tmp_path,
                                                                           settings, toy):
    run_evolution(settings(generations=2), tmp_path, evaluate=toy)
    with pytest.raises(ValueError) as err:
        run_evolution(settings(generations=4, genome={"weight_sigma": 0.3}), tmp_path,
                      evaluate=toy)
    message = str(err.value)
    assert message.startswith("genome.weight_sigma: the checkpoint ") and \
        "genome.weight_sigma=0.5, not 0.3" in message, message
    assert len(message) < 200 + len(str(tmp_path))  # not the whole GenomeConfig twice


def test_a_checkpoint_with_the_genome_as_a_repr_resumes_and_names_a_changed_field(
        tmp_path, settings, toy):
    # Checkpoints before 2026-12-18 record repr(GenomeConfig(...)), not its fields.
    from torchsoft.evolution.checkpoint import save_checkpoint
    from torchsoft.genome import GenomeConfig

    run_evolution(settings(generations=2, genome={"min_filled": 0.2}), tmp_path, evaluate=toy)
    ckpt = load_checkpoint(tmp_path)
    identity = json.loads(ckpt["identity"])
    identity["genome"] = repr(GenomeConfig(min_filled=0.2))
    save_checkpoint(tmp_path, {**{k: v for k, v in ckpt.items()
                                  if k not in ("format", "version")},
                               "identity": json.dumps(identity)})
    with pytest.raises(ValueError, match="^genome.min_filled: .* genome.min_filled=0.2, not 0.1"):
        run_evolution(settings(generations=4), tmp_path, evaluate=toy)
    run_evolution(settings(generations=4, genome={"min_filled": 0.2}), tmp_path, evaluate=toy)
    assert load_checkpoint(tmp_path)["generation"] == 4


def test_run_json_records_every_genome_and_sim_setting(tmp_path, settings, toy):
    import dataclasses

    from torchsoft.genome import GenomeConfig

    run_evolution(settings(generations=1, genome={"weight_sigma": 0.3}), tmp_path, evaluate=toy)
    run = json.loads((tmp_path / "run.json").read_text())
    expected = json.loads(json.dumps(dataclasses.asdict(GenomeConfig(weight_sigma=0.3))))
    assert run["genome"] == expected
    assert "cycles" in run["sim"] and "volumetric" in run["sim"]


@pytest.mark.parametrize("missing", [("voxelyze",), ("voxelyze", "volumetric")])
def test_a_checkpoint_that_predates_a_setting_resumes_only_as_it_was_made(tmp_path, settings,
                                                                         toy, missing):
    # A run checkpointed before SimConfig.voxelyze (2026-12-18) ran the Voxelyze library's
    # physics, and one from before SimConfig.volumetric (2026-12-17) also ran without its
    # volumetric stress: resuming either with today's default (VX1) is refused, naming the
    # key and the value it was made with; with those values it resumes.
    from torchsoft.evolution.checkpoint import save_checkpoint

    made = {"voxelyze": "vx2", "volumetric": False}
    run_evolution(settings(generations=2, sim=made), tmp_path, evaluate=toy)
    ckpt = load_checkpoint(tmp_path)
    identity = json.loads(ckpt["identity"])
    for key in missing:
        del identity["sim"][key]
    save_checkpoint(tmp_path, {**{k: v for k, v in ckpt.items()
                                  if k not in ("format", "version")},
                               "identity": json.dumps(identity)})
    with pytest.raises(ValueError, match="^sim.voxelyze: the checkpoint .* "
                                         "sim.voxelyze='vx2', not 'vx1'"):
        run_evolution(settings(generations=4), tmp_path, evaluate=toy)
    with pytest.raises(ValueError, match="^sim.volumetric: .* sim.volumetric=False, not True"):
        run_evolution(settings(generations=4, sim={"voxelyze": "vx2", "volumetric": True}),
                      tmp_path, evaluate=toy)
    run_evolution(settings(generations=4, sim=made), tmp_path, evaluate=toy)
    assert load_checkpoint(tmp_path)["generation"] == 4


def test_unreadable_checkpoint_is_a_clear_error(tmp_path, settings, toy):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="checkpoint: .* is unreadable"):
        run_evolution(settings(), tmp_path, evaluate=toy)


SCRIPT_ARGS = ["resolution=4", "population=6", "trials=2", "generations=24", "checkpoint_every=3",
               "sim.settle_time=0.05", "sim.cycles=2", "log.progress=lines"]


def _script(run_dir):
    script = Path(__file__).resolve().parents[2] / "scripts" / "evolve.py"
    return subprocess.Popen([sys.executable, str(script), *SCRIPT_ARGS, f"hydra.run.dir={run_dir}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


@pytest.mark.slow
def test_sigkilled_script_relaunched_with_the_same_run_dir_equals_uninterrupted(tmp_path, history):
    reference = tmp_path / "reference"
    assert _script(reference).wait(timeout=300) == 0
    killed = tmp_path / "killed"
    rng = np.random.default_rng(1)
    kills = 0
    proc = _script(killed)
    while kills < 3:
        seen = _checkpoint_generation(killed)
        deadline = time.monotonic() + 120
        while proc.poll() is None and _checkpoint_generation(killed) <= seen:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        if proc.poll() is not None:
            break
        time.sleep(rng.uniform(0.0, 0.3))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
        proc = _script(killed)
    assert proc.wait(timeout=300) == 0, proc.stderr.read().decode()
    assert kills >= 1
    assert history(killed) == history(reference)
    assert _champions(killed) == _champions(reference)


def test_run_json_champions_and_checkpoints_record_the_physics_code(tmp_path, settings, toy):
    import torchsoft as ts
    from torchsoft.physics.model import physics_code

    run_evolution(settings(generations=2, checkpoint_every=1), tmp_path, evaluate=toy)
    code = physics_code(ts.SimConfig())
    assert code.startswith("beam:") and len(code) == len("beam:") + 12
    assert json.loads((tmp_path / "run.json").read_text())["physics_code"] == code
    assert load_checkpoint(tmp_path)["physics_code"] == code
    for path in (tmp_path / "champions").iterdir():
        assert ts.load_robots_with_metadata(path)[1]["physics_code"] == code, path.name


def test_resuming_on_other_physics_code_warns_and_names_both(tmp_path, settings, toy, caplog):
    from torchsoft.evolution.checkpoint import save_checkpoint

    run_evolution(settings(generations=2), tmp_path, evaluate=toy)
    ckpt = load_checkpoint(tmp_path)
    save_checkpoint(tmp_path, {**{k: v for k, v in ckpt.items()
                                  if k not in ("format", "version")},
                               "physics_code": "beam:000000000000"})
    with caplog.at_level("WARNING", logger="torchsoft.evolution.run"):
        run_evolution(settings(generations=3), tmp_path, evaluate=toy)
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("beam:000000000000" in m and "round differently" in m for m in warned), warned
    assert load_checkpoint(tmp_path)["physics_code"] != "beam:000000000000"  # this code's now


def test_finished_best_reads_a_finished_run_and_nothing_else(tmp_path, settings, toy):
    """What a relaunch of a finished run would return at once (the SLURM launcher skips
    such a sweep point): the final bests of a run at its generations; None for no run, a
    run cut short, or a finished run asked for more generations."""
    from dataclasses import replace

    from torchsoft.evolution.run import finished_best

    s = settings(trials=2, generations=6, checkpoint_every=2)
    assert finished_best(s, tmp_path / "none") is None
    summary = run_evolution(s, tmp_path / "run", evaluate=toy)
    assert finished_best(s, tmp_path / "run") == summary.best
    assert finished_best(replace(s, generations=8), tmp_path / "run") is None  # to extend
    with pytest.raises(ValueError, match="population"):  # another run's directory
        finished_best(replace(s, population=8), tmp_path / "run")
    cut = tmp_path / "cut"
    run_evolution(replace(s, generations=4), cut, evaluate=toy)  # finished at 4 ...
    assert finished_best(s, cut) is None  # ... is at 4 of 6: resumed, not finished
