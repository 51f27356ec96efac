"""Rerun recordings: one headless ``trial-<seed>.rrd`` per trial (SPEC section 6).

Each recording stores a blueprint and logs, on the ``generation`` timeline,

* ``fitness/best``, ``fitness/median`` (valid survivors) and ``fitness/age_zero`` (mean of
  the generation's age-zero individuals, the paper's age-zero trend);
* ``waterfall``: the rainbow waterfall (see :mod:`torchsoft.telemetry.waterfall`);
* ``pareto/population`` and ``pareto/front``: survivors as (age, -fitness) points, so
  fitter is up in the 2D view, and the non-dominated staircase;
* ``best/morphology``: the fittest robot's voxels, re-logged only when its id changes;

and on the ``sim_time`` timeline ``gait/gen-<g>/body|com``: the champion re-simulated at
every ``gait_every``-th generation and at the end, each gait shifted sideways so they walk
side by side.

The evolution loop hands over the same columns it gives the history writer, plus the
best ids and a lazy way to express the champions. Per-generation values are buffered and
sent as columns (one chunk per entity and flush), and nothing is logged with wall-clock
time, so two runs with the same seed give equal files (``rerun rrd compare``). On resume
the recording is rebuilt from the committed history parts and :meth:`state_dict` (same
rows; chunk boundaries differ, so compare a resumed file entity by entity).

Cost (shared 2-core CPU, R=5, P=25, 200 generations, settle 0.05 s, 1 cycle, defaults):
2.3-2.5 ms of logging per generation, 2.8% of the run (less with longer evaluations);
~2.1 KB per generation plus ~74 KB per 100-frame gait. A 5000-generation trial thus
gives about 10 MB + 51 gaits x 74 KB, roughly 14 MB, and ~12 s of logging.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch

import torchsoft as ts
from torchsoft.telemetry.viewer import open_streams
from torchsoft.telemetry.voxels import morphology_boxes, send_gait, simulate_gaits
from torchsoft.telemetry.waterfall import morph_colors, pareto_front

# () -> each trial's fittest robot, [T] robots in seed order.
Champions = Callable[[], ts.Robots]


@dataclasses.dataclass(frozen=True)
class RecordingSettings:
    """What goes into the recordings (``log.*`` keys).

    Attributes:
        waterfall_every: generations between waterfall and Pareto snapshots; 0: none.
        gait_every: generations between champion gaits (from 0); 0: only the final one.
        gait_frames: frames recorded per gait; 0: no gaits.
        flush_every: generations buffered before they are sent.
        flush_s: with a live viewer, seconds after which a non-empty buffer is sent anyway.
            Headless files flush by generation count only, so they do not depend on timing.
    """

    waterfall_every: int = 1
    gait_every: int = 100
    gait_frames: int = 100
    flush_every: int = 100
    flush_s: float = 10.0


def blueprint() -> rrb.Blueprint:
    everything = rrb.VisibleTimeRange("generation", start=rrb.TimeRangeBoundary.infinite(),
                                      end=rrb.TimeRangeBoundary.cursor_relative())
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/fitness", name="fitness"),
                rrb.TimeSeriesView(origin="/waterfall", name="rainbow waterfall",
                                   plot_legend=rrb.PlotLegend(visible=False),
                                   time_ranges=everything),
            ),
            rrb.Vertical(
                rrb.Spatial3DView(origin="/best", name="best morphology"),
                rrb.Spatial2DView(origin="/pareto", name="Pareto front (age, -fitness)"),
                rrb.Spatial3DView(origin="/gait", name="champion gaits (sim_time)"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class TrialRecordings:
    """One Rerun recording per trial, saved to ``run_dir/<name>.rrd``.

    Args:
        run_dir: where the ``.rrd`` files go.
        seeds: [T] the trial seeds.
        sim: the evaluation settings (gaits are re-simulated with them).
        settings: what to log.
        viewer: 'none', 'spawn' or 'web' (see :mod:`torchsoft.telemetry.viewer`).
        names: [T] file stems and recording ids; default ``trial-<seed>``.
    """

    def __init__(self, run_dir: str | os.PathLike, seeds: list[int] | tuple[int, ...],
                 sim: ts.SimConfig, settings: RecordingSettings | None = None,
                 viewer: str = "none", names: list[str] | tuple[str, ...] | None = None,
                 ) -> None:
        self.seeds = tuple(int(s) for s in seeds)
        names = [f"trial-{s}" for s in self.seeds] if names is None else list(names)
        self.sim, self.settings = sim, settings or RecordingSettings()
        paths = [Path(run_dir) / f"{name}.rrd" for name in names]
        self.streams = open_streams(paths, names, blueprint(),
                                    viewer)
        for stream in self.streams:
            for name, rgb in (("best", (230, 90, 40)), ("median", (60, 120, 220)),
                              ("age_zero", (90, 180, 90))):
                stream.log(f"fitness/{name}", rr.SeriesLines(names=name, colors=rgb),
                           static=True)
            stream.log("waterfall", rr.SeriesPoints(markers="circle", marker_sizes=1.5),
                       static=True)
            stream.log("best/morphology", rr.Boxes3D.from_fields(fill_mode="solid"),
                       static=True)
        self._buffer: list[dict[str, np.ndarray]] = []
        self._last_flush = time.monotonic()
        self._live = viewer != "none"
        # Replayable events: best-morphology changes and gaits (kept for resume).
        self.best_ids = np.full(len(self.seeds), -1, dtype=np.int64)
        self.events: list[dict] = []
        self.gaits = 0

    # -- per generation ----------------------------------------------------------------

    def log_generation(self, columns: dict[str, np.ndarray], *,
                       best_ids: np.ndarray | None = None,
                       champions: Champions | None = None) -> None:
        """Log one generation of every trial.

        Args:
            columns: the history columns of the generation (``GenerationRecord.columns``):
                [T*M] rows, trial-major.
            best_ids: [T] id of each trial's fittest survivor (for the morphology view).
            champions: () -> [T] champion robots; called only when a best changed or a gait
                is due.
        """
        g = int(columns["generation"][0])
        t = len(self.seeds)
        rows = {k: np.asarray(columns[k]).reshape(t, -1)
                for k in ("id", "morph_id", "age", "fitness", "survived")}  # each [T, M]
        self._buffer.append({"generation": g, **rows})
        if best_ids is not None and champions is not None:
            self._log_events(g, np.asarray(best_ids, dtype=np.int64), champions)
        if (len(self._buffer) >= self.settings.flush_every
                or (self._live
                    and time.monotonic() - self._last_flush >= self.settings.flush_s)):
            self.flush()

    def _gait_due(self, g: int) -> bool:
        every = self.settings.gait_every
        return every > 0 and self.settings.gait_frames > 0 and g % every == 0

    def _log_events(self, g: int, best_ids: np.ndarray, champions: Champions) -> None:
        changed = best_ids != self.best_ids
        gait = self._gait_due(g)
        if not (changed.any() or gait):
            return
        robots = champions()
        material = robots.material.cpu().numpy().astype(np.uint8)  # [T, X, Y, Z]
        for t in np.flatnonzero(changed):
            self._event({"kind": "best", "generation": g, "trial": int(t),
                         "id": int(best_ids[t]), "material": material[t]})
        self.best_ids = best_ids.copy()
        if gait:
            self.log_gait(g, robots)

    def log_gait(self, generation: int, robots: ts.Robots) -> None:
        """Re-simulate [T] champions and log their gaits under ``gait/gen-<g>``."""
        self._event({"kind": "gait", "generation": int(generation),
                     "material": robots.material.cpu().numpy().astype(np.uint8),
                     "phase": robots.phase.cpu().numpy(),
                     "frequency": robots.frequency.cpu().numpy()})

    def finish(self, generation: int, champions: Champions) -> None:
        """The final gait (unless one was logged at this generation)."""
        if not self._gait_due(generation) and self.settings.gait_frames > 0:
            self.log_gait(generation, champions())

    def _event(self, event: dict) -> None:
        self.events.append(event)
        self._send_event(event)

    def _send_event(self, e: dict) -> None:
        g = e["generation"]
        index = [rr.TimeColumn("generation", sequence=[g])]
        if e["kind"] == "best":
            centers, half_sizes, colors = morphology_boxes(e["material"], self.sim.voxel_size)
            stream = self.streams[e["trial"]]
            stream.send_columns("best/morphology", indexes=index,
                                columns=rr.Boxes3D.columns(
                                    centers=centers, half_sizes=half_sizes, colors=colors,
                                ).partition([len(centers)]))
            stream.send_columns("best/id", indexes=index,
                                columns=rr.TextDocument.columns(text=[f"id {e['id']}"]))
            return
        robots = ts.Robots(material=_t(e["material"]).long(), phase=_t(e["phase"]),
                           frequency=_t(e["frequency"]))
        res = simulate_gaits(robots, self.sim, self.settings.gait_frames)
        shift = (0.0, self.gaits * (robots.material.shape[2] + 3) * self.sim.voxel_size, 0.0)
        for t, stream in enumerate(self.streams):
            send_gait(stream, f"gait/gen-{g:06d}", res, t, e["material"][t],
                      self.sim.voxel_size, shift)
        self.gaits += 1

    # -- buffered per-generation columns ---------------------------------------------

    def flush(self) -> None:
        """Send the buffered generations, one column chunk per entity and trial."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        gens = np.array([b["generation"] for b in self._buffer], dtype=np.int64)  # [G]
        for t, stream in enumerate(self.streams):
            self._send_curves(stream, gens, [{k: v[t] if k != "generation" else v
                                              for k, v in b.items()} for b in self._buffer])
        self._buffer = []

    def _send_curves(self, stream: rr.RecordingStream, gens: np.ndarray, rows: list[dict]):
        curves = {"best": [], "median": [], "age_zero": []}
        for r in rows:
            f, alive = r["fitness"], r["survived"]
            ok = np.isfinite(f)
            s, z = f[alive & ok], f[(r["age"] == 0) & ok]
            curves["best"].append(s.max() if s.size else np.nan)
            curves["median"].append(np.median(s) if s.size else np.nan)
            curves["age_zero"].append(z.mean() if z.size else np.nan)
        for name, v in curves.items():
            v = np.asarray(v, dtype=np.float64)
            ok = np.isfinite(v)
            if ok.any():
                stream.send_columns(f"fitness/{name}",
                                    indexes=[rr.TimeColumn("generation", sequence=gens[ok])],
                                    columns=rr.Scalars.columns(scalars=v[ok]))
        every = self.settings.waterfall_every
        snap = [i for i, g in enumerate(gens) if every > 0 and g % every == 0]
        if not snap:
            return
        self._send_waterfall(stream, gens[snap], [rows[i] for i in snap])
        self._send_pareto(stream, gens[snap], [rows[i] for i in snap])

    @staticmethod
    def _send_waterfall(stream: rr.RecordingStream, gens: np.ndarray, rows: list[dict]):
        fit = np.stack([r["fitness"][r["survived"]] for r in rows])  # [G, P]
        morph = np.stack([r["morph_id"][r["survived"]] for r in rows])  # [G, P]
        g, p = fit.shape
        fit = np.where(np.isfinite(fit), fit, np.nan)
        index = [rr.TimeColumn("generation", sequence=gens)]
        stream.send_columns("waterfall", indexes=index,
                            columns=rr.Scalars.columns(scalars=fit.reshape(-1)).partition(
                                [p] * g))
        stream.send_columns("waterfall", indexes=index,
                            columns=rr.SeriesPoints.columns(
                                colors=morph_colors(morph.reshape(-1))).partition([p] * g))

    @staticmethod
    def _send_pareto(stream: rr.RecordingStream, gens: np.ndarray, rows: list[dict]):
        points, colors, fronts, lengths = [], [], [], []
        for r in rows:
            keep = r["survived"] & np.isfinite(r["fitness"])
            age, fit = r["age"][keep].astype(np.float64), r["fitness"][keep]
            xy = np.stack([age, -fit], axis=1)  # [N, 2], fitter is up
            points.append(xy)
            colors.append(morph_colors(r["morph_id"][keep]))
            lengths.append(len(xy))
            front = xy[pareto_front(age, fit)]
            front = front[np.argsort(front[:, 0], kind="stable")]  # older is fitter
            fronts.append(staircase(front))
        index = [rr.TimeColumn("generation", sequence=gens)]
        stream.send_columns("pareto/population", indexes=index,
                            columns=rr.Points2D.columns(
                                positions=np.concatenate(points), colors=np.concatenate(colors),
                            ).partition(lengths))
        stream.send_columns("pareto/front", indexes=index,
                            columns=rr.LineStrips2D.columns(strips=fronts))

    # -- resume -----------------------------------------------------------------------

    def state_dict(self) -> dict:
        """The events so far, as tensors (checkpoints load with ``weights_only``)."""
        def tensors(e: dict) -> dict:
            return {k: _t(v) if isinstance(v, np.ndarray) else v for k, v in e.items()}

        return {"best_ids": _t(self.best_ids), "events": [tensors(e) for e in self.events]}

    def resume(self, state: dict | None, history_parts: list[Path]) -> None:
        """Rebuild the recording of a checkpointed run: history parts, then the events."""
        import pyarrow.parquet as pq

        names = ["generation", "id", "morph_id", "age", "fitness", "survived", "trial"]
        for part in history_parts:
            table = pq.read_table(part, columns=names)
            cols = {k: table[k].to_numpy() for k in names}
            starts = np.flatnonzero(np.diff(cols["generation"], prepend=-1) != 0)
            for a, b in zip(starts, [*starts[1:], len(cols["generation"])], strict=True):
                self.log_generation({k: v[a:b] for k, v in cols.items()})
        if state is not None:
            for event in state["events"]:
                self._event({k: v.numpy() if isinstance(v, torch.Tensor) else v
                             for k, v in event.items()})
            self.best_ids = np.asarray(state["best_ids"], dtype=np.int64)

    def close(self) -> None:
        self.flush()
        for stream in self.streams:
            stream.flush()
            stream.disconnect()
        self.streams = []


def staircase(front: np.ndarray) -> np.ndarray:
    """[2K-1, 2] the step line through [K, 2] front points sorted by age: each fitness
    holds until the next, older and fitter point."""
    if len(front) < 2:
        return front
    corners = np.stack([front[1:, 0], front[:-1, 1]], axis=1)  # [K-1, 2]
    out = np.empty((2 * len(front) - 1, 2))
    out[0::2], out[1::2] = front, corners
    return out


def _t(x: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(x))
