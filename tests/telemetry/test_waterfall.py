"""The waterfall chart: points in data units, a transform that always holds them all, and
one set of visible tick labels at a time."""

import numpy as np
import rerun as rr

from torchsoft.telemetry import chart
from torchsoft.telemetry.waterfall import AWAY, Waterfall

G, P = 30, 5


def rows(seed: int = 0) -> list[dict]:
    """G generations of P survivors whose fitness climbs from ~0 to ~20 (one diverged)."""
    rng = np.random.default_rng(seed)
    out = []
    for g in range(G):
        fit = rng.uniform(-0.3, 0.7, P) * (1 + g) ** 0.9
        if g == 7:
            fit[2] = -np.inf
        out.append({"id": np.arange(P) + P * g, "age": rng.integers(0, 9, P),
                    "fitness": fit, "morph_id": rng.integers(0, 4, P) + g,
                    "survived": np.ones(P, dtype=bool)})
    return out


def record(tmp_path, generations):
    path = tmp_path / "w.rrd"
    stream = rr.RecordingStream("test", recording_id="w",
                                batcher_config=rr.ChunkBatcherConfig.NEVER())
    stream.save(path)
    w = Waterfall(generations)
    w.log_static(stream)
    data = rows()
    for lo in range(0, G, 10):  # three flushes
        w.send(stream, np.arange(lo, lo + 10), data[lo:lo + 10])
    stream.flush()
    stream.disconnect()
    out: dict[str, list] = {}
    for c in rr.chunk.RrdReader(path).stream().to_chunks():
        if not c.is_static:
            out.setdefault(c.entity_path, []).append(c.to_record_batch())
    return data, out


def column(batches, name):
    """(generations, values) of every row holding the component ``name``."""
    gens, vals = [], []
    for b in batches:
        if name in b.schema.names:
            gens += b.column("generation").to_pylist()
            vals += b.column(name).to_pylist()
    return np.asarray(gens), vals


def test_the_transform_in_force_at_each_generation_holds_every_point_so_far(tmp_path):
    data, cs = record(tmp_path, generations=G)
    pg, pos = column(cs["/waterfall/points"], "Points2D:positions")
    tg, scale = column(cs["/waterfall/points"], "Transform3D:scale")
    _, shift = column(cs["/waterfall/points"], "Transform3D:translation")
    assert list(pg) == list(range(G)) and tg[0] == 0 and len(tg) >= 3  # it grew
    assert all(len(p) == P - (g == 7) for g, p in zip(pg, pos, strict=True))  # -inf left out
    for g in range(G):
        k = np.flatnonzero(tg <= g)[-1]  # latest-at: the transform in force at g
        s, t = np.asarray(scale[k][0])[:2], np.asarray(shift[k][0])[:2]
        xy = np.concatenate([np.asarray(p) for p in pos[:g + 1]])
        box = xy * s + t
        assert (box[:, 0] > 0).all() and (box[:, 0] < chart.WIDTH).all(), g
        assert (box[:, 1] >= 0).all() and (box[:, 1] <= chart.HEIGHT).all(), g
    # Data are in data units: a point's position is (generation, its fitness).
    assert np.allclose(np.asarray(pos[3])[:, 1], data[3]["fitness"])
    assert (np.asarray(pos[3])[:, 0] == 3).all()


def test_old_tick_labels_move_away_when_the_next_scale_takes_over(tmp_path):
    _, cs = record(tmp_path, generations=G)
    tg, _ = column(cs["/waterfall/points"], "Transform3D:scale")
    ticks = sorted((p for p in cs if p.startswith("/waterfall/ticks/")),
                   key=lambda p: int(p.rsplit("/", 1)[1]))
    assert len(ticks) == len(tg)  # one set of labels per scale
    for k, path in enumerate(ticks):
        lg, labels = column(cs[path], "Points2D:labels")
        assert list(lg) == [tg[k]] and "generation" in labels[0]
        assert chart.FITNESS_TITLE in labels[0]
        mg, moved = column(cs[path], "Transform3D:translation")
        if k + 1 < len(ticks):
            assert list(mg) == [tg[k + 1]] and tuple(moved[0][0]) == AWAY, path
        else:
            assert len(mg) == 0  # the current labels stay


def test_a_run_past_its_expected_length_widens_the_generation_axis(tmp_path):
    _, cs = record(tmp_path, generations=12)  # the run goes on to generation 29
    tg, scale = column(cs["/waterfall/points"], "Transform3D:scale")
    _, shift = column(cs["/waterfall/points"], "Transform3D:translation")
    s, t = scale[-1][0][0], shift[-1][0][0]
    assert (chart.WIDTH - t) / s > G - 1  # the box's right end lies past the last point
    lg, labels = column(cs[sorted(p for p in cs if "/ticks/" in p)[-1]], "Points2D:labels")
    assert "12" not in labels[0][:3]  # the x ticks name the widened axis, not 0, 6, 12


def test_scale_maps_its_ranges_onto_the_box():
    s = chart.Scale(-1.0, 11.0, -2.0, 8.0)
    box = s.to_box(np.array([-1.0, 11.0, 5.0]), np.array([8.0, -2.0, 3.0]))
    assert np.allclose(box, [[0, 0], [chart.WIDTH, chart.HEIGHT],
                             [0.5 * chart.WIDTH, 0.5 * chart.HEIGHT]])
    assert chart.fitness_range(-0.35, 6.85) == (-0.4, 8.0)
    assert chart.fitness_range(0.0, 0.0) == (0.0, 1.0)
