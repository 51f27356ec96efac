"""Each trial's .rrd holds the blueprint, the curves, the waterfall, morphologies and gaits."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

import torchsoft as ts
from torchsoft.evolution.run import run_evolution
from torchsoft.evolution.settings import EvolveSettings, LogSettings
from torchsoft.evolution.step import simulate_evaluator
from torchsoft.palette import morph_colors
from torchsoft.telemetry.pareto import pareto_front, staircase

RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent))
GENERATIONS = 6


def tiny(**log) -> EvolveSettings:
    return EvolveSettings(
        seed=3, trials=2, generations=GENERATIONS, population=3, checkpoint_every=4,
        resolution=3, sim={"settle_time": 0.05, "cycles": 1.0},
        log=LogSettings(progress="off", gait_every=4, gait_frames=8, **log))


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory):
    dirs = [tmp_path_factory.mktemp(f"run{k}") for k in range(2)]
    for d in dirs:
        run_evolution(tiny(), d)
    return dirs


def chunks(path: Path) -> dict[str, list]:
    """Temporal chunks by entity path (static ones under '<path>:static')."""
    out: dict[str, list] = {}
    for c in rr.chunk.RrdReader(path).stream().to_chunks():
        out.setdefault(c.entity_path + (":static" if c.is_static else ""), []).append(c)
    return out


def generations(cs: list) -> list[int]:
    return sorted(g for c in cs for g in c.to_record_batch().column("generation").to_pylist())


def test_recording_has_curves_waterfall_pareto_for_every_generation(run_dirs):
    cs = chunks(run_dirs[0] / "trial-3.rrd")
    every = list(range(GENERATIONS + 1))
    for entity in ("/fitness/best", "/fitness/median", "/pareto/population", "/pareto/front"):
        assert generations(cs[entity]) == every, entity
    labels = generations(cs["/pareto/labels"])
    assert labels[0] == 0 and set(labels) <= set(every)  # where the axes' scales change
    # The waterfall's scalars and its per-point colours: one row each per generation.
    assert generations(cs["/waterfall"]) == sorted(every + every)


def test_recording_has_morphologies_gaits_and_a_blueprint(run_dirs):
    reader = rr.chunk.RrdReader(run_dirs[0] / "trial-4.rrd")
    assert [e.recording_id for e in reader.recordings()] == ["trial-4"]
    assert len(reader.blueprints()) == 1
    cs = chunks(run_dirs[0] / "trial-4.rrd")
    assert generations(cs["/best/morphology"])[0] == 0  # the initial best, then changes only
    assert generations(cs["/best/morphology"]) == generations(cs["/best/label"])
    # Gaits at 0 and 4 (gait_every=4) and at the end (6), each on sim_time.
    gaits = sorted(p for p in cs if p.startswith("/gait/") and not p.endswith(":static"))
    parts = ("body", "com", "label", "lane")
    assert gaits == [f"/gait/gen-{g:06d}/{part}" for g in (0, 4, 6) for part in parts]
    body = cs["/gait/gen-000006/body"][-1].to_record_batch()
    assert "sim_time" in body.schema.names and body.num_rows >= 2
    # ...and at their generation on the generation timeline, never before it.
    for g in (0, 4, 6):
        for part in parts:
            assert set(generations(cs[f"/gait/gen-{g:06d}/{part}"])) == {g}, (g, part)


def test_blueprint_opens_on_the_generation_timeline(run_dirs):
    reader = rr.chunk.RrdReader(run_dirs[0] / "trial-3.rrd")
    (store,) = reader.blueprints()
    timelines = [c.to_record_batch().column("TimePanelBlueprint:timeline").to_pylist()
                 for c in reader.stream(store=store).to_chunks() if c.entity_path == "/time_panel"
                 and "TimePanelBlueprint:timeline" in c.to_record_batch().schema.names]
    assert timelines == [[["generation"]]]


def test_no_static_geometry_stands_in_for_missing_data(run_dirs):
    """A static half size with temporal centres draws a box at the origin wherever the
    centres are missing (the stray cube): only styles may be static."""
    for entity, cs in chunks(run_dirs[0] / "trial-3.rrd").items():
        if entity.endswith(":static") and not entity.startswith("/pareto/axes"):
            for c in cs:
                names = set(c.to_record_batch().schema.names)
                assert not names & {"Boxes3D:half_sizes", "Boxes3D:centers",
                                    "Points2D:positions", "Points3D:positions",
                                    "LineStrips3D:strips"}, (entity, names)


@pytest.mark.skipif(RERUN is None, reason="the rerun CLI is not installed next to this Python")
def test_rrd_files_verify_and_two_runs_with_the_same_seed_compare_equal(run_dirs):
    a, b = (d / "trial-3.rrd" for d in run_dirs)
    for path in (a, b):
        subprocess.run([RERUN, "rrd", "verify", str(path)], check=True, timeout=120,
                       capture_output=True)
    same = subprocess.run([RERUN, "rrd", "compare", str(a), str(b)], capture_output=True,
                          timeout=120)
    assert same.returncode == 0, same.stderr.decode()[-2000:]
    other = subprocess.run([RERUN, "rrd", "compare", str(a), str(run_dirs[1] / "trial-4.rrd")],
                           capture_output=True, timeout=120)
    assert other.returncode != 0  # the comparison can fail


def test_resumed_run_rebuilds_the_same_curves_and_events(tmp_path, run_dirs):
    class Stop(Exception):
        pass

    calls = {"n": 0}
    inner = simulate_evaluator(ts.SimConfig(settle_time=0.05, cycles=1.0))

    def crash_after_checkpoint(robots):
        calls["n"] += 1
        if calls["n"] == 6:  # generation 5, after the checkpoint at 4
            raise Stop
        return inner(robots)

    with pytest.raises(Stop):
        run_evolution(tiny(), tmp_path, evaluate=crash_after_checkpoint)
    run_evolution(tiny(), tmp_path)
    resumed, fresh = chunks(tmp_path / "trial-3.rrd"), chunks(run_dirs[0] / "trial-3.rrd")
    for entity in ("/fitness/best", "/fitness/age_zero", "/waterfall", "/pareto/population",
                   "/best/morphology", "/best/label"):
        assert generations(resumed[entity]) == generations(fresh[entity]), entity
    for g in (0, 4, 6):
        rows = [sum(c.num_rows for c in d[f"/gait/gen-{g:06d}/body"]) for d in (resumed, fresh)]
        assert rows[0] == rows[1] > 1
    # Same rows; the chunks split differently (a resumed run flushes at the resume), so
    # `rerun rrd compare` is not expected to pass here.


def test_morph_colors_are_stable_per_id_and_differ_between_ids():
    ids = np.array([5, -7, 5, 2**62, 11], dtype=np.int64)
    c = morph_colors(ids)
    assert c.shape == (5, 3) and c.dtype == np.uint8
    assert (c[0] == c[2]).all() and len({tuple(x) for x in c}) == 4
    assert (morph_colors(ids[:1]) == c[:1]).all()  # independent of the batch


def test_pareto_front_equals_the_pairwise_definition():
    rng = np.random.default_rng(0)
    age = rng.integers(0, 6, 40)
    fit = rng.integers(0, 8, 40).astype(float)
    front = pareto_front(age, fit)
    dom = ((age[:, None] <= age[None]) & (fit[:, None] >= fit[None])
           & ((age[:, None] < age[None]) | (fit[:, None] > fit[None])))  # [i dominates j]
    undominated = ~dom.any(0)
    # Duplicates of a front point keep one representative.
    assert (front <= undominated).all()
    pairs = {(a, f) for a, f in zip(age[undominated], fit[undominated], strict=True)}
    assert {(a, f) for a, f in zip(age[front], fit[front], strict=True)} == pairs
    line = staircase(np.array([[0.0, -1.0], [2.0, -3.0], [5.0, -4.0]]))
    assert line.tolist() == [[0, -1], [2, -1], [2, -3], [5, -3], [5, -4]]


def test_recorded_gaits_walk_in_separate_lanes(run_dirs):
    cs = chunks(run_dirs[0] / "trial-3.rrd")
    spans = []
    for g in (0, 4, 6):
        rows = [c.to_record_batch() for c in cs[f"/gait/gen-{g:06d}/body"]]
        y = np.concatenate([np.asarray(r.column("Boxes3D:centers").flatten().flatten())
                            .reshape(-1, 3)[:, 1] for r in rows
                            if "Boxes3D:centers" in r.schema.names])
        spans.append((y.min(), y.max()))
    spans.sort()
    for (_, hi), (lo, _) in zip(spans, spans[1:], strict=False):
        assert lo > hi  # no two gaits share a strip of floor
