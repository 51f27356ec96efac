"""Measure the two waterfall archetypes (not a test): python tests/telemetry/bench_waterfall.py

A synthetic 5000-generation trial, P=25, where each generation about 6 survivors are new
morphologies (~30 000 in all). Prints JSON: seconds to log and .rrd bytes, for (a) the 2D
chart recording.py logs (torchsoft.telemetry.waterfall: one entity of points with hover
labels, colours changing from row to row), (b) the same points as one time series
entity (the first version: no hover labels) and (c) one entity per morphology.
"""

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rerun as rr

from torchsoft.palette import morph_colors
from torchsoft.telemetry.waterfall import Waterfall


def synthetic(g: int = 5000, p: int = 25, new: int = 6, seed: int = 0):
    rng = np.random.default_rng(seed)
    morph = np.zeros((g, p), dtype=np.int64)
    fit = np.zeros((g, p))
    morph[0] = np.arange(p)
    nxt = p
    for k in range(1, g):
        morph[k] = morph[k - 1]
        slots = rng.choice(p, new, replace=False)
        morph[k, slots] = np.arange(nxt, nxt + new)
        nxt += new
        fit[k] = fit[k - 1]
        fit[k, slots] = fit[k - 1].max() * rng.uniform(0.5, 1.02, new) + rng.uniform(0, 0.01)
    return morph, fit, nxt


def chart(path: Path, morph, fit, flush=100):
    s = rr.RecordingStream("bench", recording_id="c")
    s.save(path)
    g, p = fit.shape
    w = Waterfall(g)
    w.log_static(s)
    for a in range(0, g, flush):
        gens = np.arange(a, min(a + flush, g))
        w.send(s, gens, [{"id": np.arange(p) + p * k, "age": np.zeros(p, dtype=np.int64),
                          "fitness": fit[k], "morph_id": morph[k],
                          "survived": np.ones(p, dtype=bool)} for k in gens])
    s.flush()
    s.disconnect()


def time_series(path: Path, morph, fit, flush=100):
    s = rr.RecordingStream("bench", recording_id="a")
    s.save(path)
    g, p = fit.shape
    for a in range(0, g, flush):
        gens = np.arange(a, min(a + flush, g))
        idx = [rr.TimeColumn("generation", sequence=gens)]
        s.send_columns("waterfall", indexes=idx, columns=rr.Scalars.columns(
            scalars=fit[gens].reshape(-1)).partition([p] * len(gens)))
        s.send_columns("waterfall", indexes=idx, columns=rr.SeriesPoints.columns(
            colors=morph_colors(morph[gens].reshape(-1))).partition([p] * len(gens)))
    s.flush()
    s.disconnect()


def entity_per_morph(path: Path, morph, fit):
    s = rr.RecordingStream("bench", recording_id="b")
    s.save(path)
    g, p = fit.shape
    flat_m, flat_g = morph.reshape(-1), np.repeat(np.arange(g), p)
    flat_f = fit.reshape(-1)
    order = np.lexsort((flat_g, flat_m))
    flat_m, flat_g, flat_f = flat_m[order], flat_g[order], flat_f[order]
    starts = np.flatnonzero(np.diff(flat_m, prepend=-1))
    colors = morph_colors(flat_m[starts])
    for k, (a, b) in enumerate(zip(starts, [*starts[1:], len(flat_m)], strict=True)):
        path_k = f"waterfall/{flat_m[a]}"
        s.log(path_k, rr.SeriesPoints(colors=colors[k], markers="circle"), static=True)
        s.send_columns(path_k, indexes=[rr.TimeColumn("generation", sequence=flat_g[a:b])],
                       columns=rr.Scalars.columns(scalars=flat_f[a:b]))
    s.flush()
    s.disconnect()


def main() -> None:
    morph, fit, n = synthetic()
    out = {"generations": fit.shape[0], "population": fit.shape[1], "morphologies": n}
    with tempfile.TemporaryDirectory() as d:
        for name, fn in (("chart", chart), ("time_series", time_series),
                         ("entity_per_morphology", entity_per_morph)):
            path = Path(d) / f"{name}.rrd"
            t = time.perf_counter()
            fn(path, morph, fit)
            out[name] = {"seconds": round(time.perf_counter() - t, 3),
                         "bytes": path.stat().st_size}
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
