"""Each trial's .rrd holds the blueprint, the curves, the waterfall, morphologies and gaits."""

import dataclasses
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
from torchsoft.telemetry import chart, layout
from torchsoft.telemetry.pareto import pareto_front, staircase
from torchsoft.telemetry.voxels import label_width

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
    # The waterfall's survivors: one row per generation (its transform rows aside).
    assert generations(points(cs["/waterfall/points"])) == every


def points(cs: list) -> list:
    """The chunks of an entity that hold Points2D positions (not its transform rows)."""
    return [c for c in cs if "Points2D:positions" in c.to_record_batch().schema.names]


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
    for entity in ("/fitness/best", "/fitness/age_zero", "/waterfall/points",
                   "/pareto/population", "/best/morphology", "/best/label"):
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


def blueprint_rows(path: Path) -> dict[str, dict]:
    """The stored blueprint: entity path -> {component: value} (the views' names too)."""
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.blueprints()
    out: dict[str, dict] = {}
    for c in reader.stream(store=store).to_chunks():
        rb = c.to_record_batch()
        out.setdefault(c.entity_path, {}).update(
            {n: rb.column(n).to_pylist()[-1][0] for n in rb.schema.names if ":" in n
             and rb.column(n).to_pylist()[-1]})
    return out


def boundary_kinds(path: Path, entity: str) -> dict[str, tuple[str, int]]:
    """The kind (Absolute, CursorRelative) and value of the two ends of the time range
    stored at ``entity``/TimeAxis:view_range (to_pylist drops a union's kind)."""
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.blueprints()
    (c,) = [c for c in reader.stream(store=store).to_chunks() if c.entity_path == entity]
    ranges = c.to_record_batch().column("TimeAxis:view_range")[-1].values  # StructArray
    out = {}
    for end in ("start", "end"):
        union = ranges.field(end)
        code = union.type_codes[0].as_py()
        kind = union.type.field(union.type.type_codes.index(code)).name
        out[end] = (kind, union.field(union.type.type_codes.index(code))[
            union.offsets[0].as_py()].as_py())
    return out


def views(rows: dict[str, dict]) -> dict[str, str]:
    """View name -> its entity path in the blueprint."""
    return {r["ViewBlueprint:display_name"]: p for p, r in rows.items()
            if "ViewBlueprint:display_name" in r}


def test_plots_have_legends_axis_titles_that_fit_and_margins(run_dirs):
    """At 1280 x 800 a third of the window holds ~45 characters of title: a key in the
    title was cut off. The curves get a legend of series names, the titles name the
    axes, and the x axis runs past both ends, so that no column sits on a border."""
    rows = blueprint_rows(run_dirs[0] / "trial-3.rrd")
    named = views(rows)
    # the fitness view names the open recording (and no timeline: it plays on sim_time too)
    fitness_name = f"trial 3: {layout.FITNESS}"
    top_row = [fitness_name, layout.WATERFALL, layout.PARETO, layout.BEST]
    assert set(top_row) <= set(named)
    assert all(len(name) <= layout.TITLE_CHARS for name in top_row)
    # the gaits' view, two thirds wide, names its muscle shading (the legend it lacked)
    assert layout.GAITS in named and len(layout.GAITS) <= 2 * layout.TITLE_CHARS
    assert "contracted" in layout.GAITS and "expanded" in layout.GAITS
    assert "voxel lengths" in layout.FITNESS and "generation" not in layout.FITNESS
    fitness = named[fitness_name]
    assert rows[f"{fitness}/PlotLegend"]["PlotLegend:visible"] is True
    # The fitness plot's x range runs from before generation 0 to a margin past the time
    # cursor (the curves ran into the right edge); not to a fixed generation, which would
    # apply on sim_time too, where the gaits' distances play (-1..7 generations is
    # -1..7 ns there).
    assert boundary_kinds(run_dirs[0] / "trial-3.rrd", f"{fitness}/TimeAxis") == {
        "start": ("Absolute", -1), "end": ("CursorRelative", 1)}
    # Its y range, written at the run's end, holds every curve with room above the best
    # (the viewer's own ran the best curve into the top edge).
    lo, hi = rows[f"{fitness}/ScalarAxis"]["ScalarAxis:range"]
    top = scalars(chunks(run_dirs[0] / "trial-3.rrd")["/fitness/best"]).max()
    assert lo == 0.0 and hi > top
    # The waterfall's chart runs past generations 0 and G (its x range, in its transform).
    cs = chunks(run_dirs[0] / "trial-3.rrd")
    moves = [c.to_record_batch() for c in cs["/waterfall/points"]
             if "Transform3D:scale" in c.to_record_batch().schema.names]
    sx, _, _ = moves[-1].column("Transform3D:scale").to_pylist()[-1][0]
    tx, _, _ = moves[-1].column("Transform3D:translation").to_pylist()[-1][0]
    x0, x1 = -tx / sx, (chart.WIDTH - tx) / sx  # the data x at the box's two ends
    assert x0 < 0 and x1 > GENERATIONS, (x0, x1)
    names = {c.to_record_batch().column("SeriesLines:names").to_pylist()[0][0]
             for entity in ("/fitness/best", "/fitness/median", "/fitness/age_zero")
             for c in cs[entity + ":static"]}
    assert names == {"best", "median survivor", "age-0 mean"}


@pytest.mark.parametrize("entity", ["/pareto/population", "/waterfall/points"])
def test_hovering_a_chart_point_names_the_individual(run_dirs, entity):
    """The hover card shows a point's instanced components: its label must say who it is
    (id, fitness, age, morphology). The waterfall's points used to be a time series, whose
    hover named only a slot index."""
    import pyarrow.parquet as pq

    table = pq.read_table(run_dirs[0] / "history.parquet")
    h = {k: table[k].to_numpy() for k in ("trial", "generation", "id", "fitness", "age",
                                           "survived", "morph_id")}
    cs = chunks(run_dirs[0] / "trial-3.rrd")
    (style,) = cs[f"{entity}:static"]
    assert style.to_record_batch().column("Points2D:show_labels").to_pylist() == [[False]]
    for c in points(cs[entity]):
        rb = c.to_record_batch()
        for g, labels in zip(rb.column("generation").to_pylist(),
                             rb.column("Points2D:labels").to_pylist(), strict=True):
            mine = (h["trial"] == 3) & h["survived"] & (h["generation"] == g)
            expected = {f"id {i}: fitness {f:.3g}, age {a} (morphology {m & 0xFFFFFF:06x})"
                        for i, f, a, m in zip(h["id"][mine], h["fitness"][mine],
                                              h["age"][mine], h["morph_id"][mine],
                                              strict=True)}
            assert set(labels) == expected, g


def test_on_the_sim_time_timeline_every_view_has_data(run_dirs):
    """Switching to sim_time to play the gaits used to empty four of the five views."""
    cs = chunks(run_dirs[0] / "trial-3.rrd")
    on_sim_time = {p.split("/")[1] for p, cc in cs.items() if not p.endswith(":static")
                   and any("sim_time" in c.to_record_batch().schema.names for c in cc)}
    assert on_sim_time >= {"fitness", "waterfall", "pareto", "best", "gait"}
    # The waterfall shows every generation there: its rows sit at sim_time 0, and its
    # view's range on sim_time is the whole timeline.
    path = run_dirs[0] / "trial-3.rrd"
    entity = f"{views(blueprint_rows(path))[layout.WATERFALL]}/VisibleTimeRanges"
    reader = rr.chunk.RrdReader(path)
    (store,) = reader.blueprints()
    (c,) = [c for c in reader.stream(store=store).to_chunks() if c.entity_path == entity]
    ranges = c.to_record_batch().column("VisibleTimeRanges:ranges").to_pylist()[-1]
    assert {r["timeline"] for r in ranges} == {"generation", "sim_time"}
    # The fitness view shows each gait's distance so far, ending at its recorded fitness.
    for g in (0, 4, 6):
        (c,) = cs[f"/fitness/gait-{g:06d}"]
        assert "generation" not in c.to_record_batch().schema.names  # not on the curves
    # A lane's label ends left of its lane, where its body never stands.
    for g in (0, 4, 6):
        label = cs[f"/gait/gen-{g:06d}/label"][0].to_record_batch()
        text = label.column("Points3D:labels").to_pylist()[0][0]
        x = np.asarray(label.column("Points3D:positions").to_pylist()[0][0])[0]
        lane = cs[f"/gait/gen-{g:06d}/lane"][0].to_record_batch()
        x0 = np.asarray(lane.column("LineStrips3D:strips").to_pylist()[0][0])[:, 0].min()
        assert x + 0.5 * label_width(text) * 0.01 < x0, (g, text)


def scalars(cs: list) -> np.ndarray:
    """The values of an entity's one chunk of Scalars."""
    (chunk,) = [c for c in cs if "Scalars:scalars" in c.to_record_batch().schema.names]
    return np.array([v[0] for v in chunk.to_record_batch().column("Scalars:scalars").to_pylist()])


def test_a_run_of_several_treatments_compares_them_in_one_recording(tmp_path):
    settings = dataclasses.replace(tiny(), treatments=["none", "morph"], generations=3)
    run_evolution(settings, tmp_path)
    path = tmp_path / "treatments.rrd"
    cs = chunks(path)
    labels = ("none", "morph-t0")
    for label in labels:
        for seed in (3, 4):
            entity = f"/best/{label}/trial-{seed}"
            assert generations(cs[entity]) == [0, 1, 2, 3], entity
            (style,) = cs[entity + ":static"]
            name = style.to_record_batch().column("SeriesLines:names").to_pylist()[0][0]
            assert name == f"{label} trial {seed}"  # each source named by treatment and trial
        assert generations(cs[f"/median/{label}"]) == [0, 1, 2, 3]
        # the spread over trials: the lowest and highest trial's best, around the median
        entities = {"median": f"/median/{label}", "lowest": f"/median/{label}/lowest",
                    "highest": f"/median/{label}/highest", 3: f"/best/{label}/trial-3",
                    4: f"/best/{label}/trial-4"}
        values = {key: scalars(cs[entity]) for key, entity in entities.items()}
        trials = np.stack([values[3], values[4]])
        assert np.array_equal(values["lowest"], trials.min(0))
        assert np.array_equal(values["highest"], trials.max(0))
        assert (values["lowest"] <= values["median"]).all()
        assert (values["median"] <= values["highest"]).all()
    rows = blueprint_rows(path)
    named = views(rows)
    assert {f"{label}: best fitness by generation" for label in labels} <= set(named)
    # one fitness scale for every view (sent once the run's range is known), so that equal
    # heights are equal fitness across the treatments; it holds every trial's best
    ranges = [rows[f"{p}/ScalarAxis"]["ScalarAxis:range"] for p in named.values()]
    assert len(ranges) == len(labels) + 1 and all(r == ranges[0] for r in ranges)
    top = max(scalars(cs[f"/best/{label}/trial-{seed}"]).max() for label in labels
              for seed in (3, 4))
    assert ranges[0][0] == 0.0 and ranges[0][1] >= top
    # The trials' own recordings are named after treatment and trial, not their start time.
    props = chunks(tmp_path / "morph-t0-trial-4.rrd")["/__properties:static"]
    assert "morph-t0-trial-4" in str([c.to_record_batch().to_pylist() for c in props])


def test_each_gait_has_one_colour_for_its_label_and_its_curve(run_dirs):
    """A gait's lane label and its distance curve on sim_time share a colour, and the
    gaits' colours differ (they were the viewer's own per entity: the legend and the
    labels disagreed, and neighbouring generations came out as near-identical greens)."""
    from torchsoft.palette import gait_color

    cs = chunks(run_dirs[0] / "trial-3.rrd")
    colours = []
    for g in (0, 4, 6):
        (curve,) = cs[f"/fitness/gait-{g:06d}:static"]
        (label,) = cs[f"/gait/gen-{g:06d}/label"]
        series = curve.to_record_batch().column("SeriesLines:colors").to_pylist()[0]
        text = label.to_record_batch().column("Points3D:colors").to_pylist()[0]
        assert series == text, g
        colours.append(series[0])
    expected = [int.from_bytes(bytes([*gait_color(k), 255]), "big") for k in range(3)]
    assert colours == expected and len(set(colours)) == 3


def test_lane_labels_keep_clear_of_their_lane_as_the_camera_backs_off():
    """The labels keep their size on screen, so under a farther camera (more columns of
    lanes) they span more of the floor: their anchor moves left so that the text ends a
    voxel before the lane starts (with 4 or more lanes it covered its own body)."""
    from torchsoft.telemetry.layout import lane_label_char
    from torchsoft.telemetry.voxels import gait_label, label_anchor, label_char, label_width

    L, x0, text = 0.01, 0.0, gait_label(20, 4.11)
    assert label_char(0.5) == label_char(1.0) < label_char(2.0) == 2 * label_char(1.0)
    chars = [lane_label_char(5, lanes, 6.0, L) for lanes in (1, 3, 6, 12)]
    # one column, then as far or farther (two columns of three still frame on their
    # height), and farther with four columns
    assert chars[0] == chars[1] <= chars[2] < chars[3]
    for char in chars:
        centre = label_anchor(text, x0, 0.0, L, char)[0]
        assert centre + 0.5 * label_width(text, char) * L == pytest.approx(x0 - L)
