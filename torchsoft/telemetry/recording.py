"""Rerun recordings: one headless recording per trial (README, "Watching a run").

Each recording is named after its trial (``morph-t0-trial-3`` in a run of several
treatments), stores a blueprint and logs, on the ``generation`` timeline,

* ``fitness/best``, ``fitness/median`` (valid survivors) and ``fitness/age_zero`` (mean of
  the generation's age-zero individuals, the paper's age-zero trend);
* ``waterfall``: the rainbow waterfall (see :mod:`torchsoft.telemetry.waterfall`);
* ``pareto/*``: survivors, the non-dominated staircase and the axes, each generation on
  its own age and fitness scales (see :mod:`torchsoft.telemetry.pareto`);
* ``best/morphology`` and ``best/label``: the fittest robot's voxels in the material
  palette, re-logged only when its id changes;

and ``gait/gen-<g>/*``: the champion re-simulated at every ``gait_every``-th generation and
at the end, each in its own lane, on ``sim_time`` (to play) and at generation g (the final
pose; see :mod:`torchsoft.telemetry.voxels`). The layout is :mod:`.layout`.

On the ``sim_time`` timeline, where the gaits play, the best morphology and the Pareto
front show the run's last (their rows also sit at ``sim_time`` 0, where the latest row
wins), the waterfall every generation (its rows sit there too), and the fitness view
shows each gait's distance so far, ``fitness/gait-<g>`` (voxel lengths along its lane;
the last frame's is the gait's fitness, up to the evaluation's own measure).

A run of several treatments also gets ``treatments.rrd``: every trial's best fitness
under ``best/<treatment>/trial-<seed>`` and each treatment's median over its trials under
``median/<treatment>``, one source per curve named by treatment and trial, to compare
the treatments side by side (:func:`torchsoft.telemetry.layout.treatments_blueprint`).

The evolution loop hands over the same columns it gives the history writer, plus the
best ids and a lazy way to express the champions. Per-generation values are buffered and
sent as columns (one chunk per entity and flush), and nothing is logged with wall-clock
time, so two runs with the same seed give equal files (``rerun rrd compare``). On resume
the recording is rebuilt from the committed history parts and :meth:`state_dict` (same
rows; chunk boundaries differ, so compare a resumed file entity by entity).

Cost (shared 2-core CPU, R=5, P=25, defaults): 1.0-1.6 ms of logging per generation
without gaits (synthetic columns, 1000 generations, medians of 3; the layout before the
Pareto axes and lanes: 1.1-1.2 ms); ~2.6 KB per generation plus ~130 KB per 100-frame
gait (the 150-generation demo re-recorded: 2.0 KB and 112 KB before). A 5000-generation
trial thus gives about 13 MB + 51 gaits x 130 KB, roughly 19 MB; the waterfall as a chart
with hover labels adds ~0.4 KB a generation (docs/speed.md), about 21 MB in all.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr
import torch

import torchsoft as ts
from torchsoft.palette import gait_color
from torchsoft.telemetry import pareto
from torchsoft.telemetry.chart import fitness_range, generation_rows
from torchsoft.telemetry.layout import blueprint, lane_label_char, treatments_blueprint
from torchsoft.telemetry.neural import floor_contacts, touch_pads
from torchsoft.telemetry.viewer import open_streams
from torchsoft.telemetry.voxels import (
    LABEL_CHAR,
    LaneColumns,
    gait_label,
    morphology_boxes,
    read_gait,
    send_gait,
    simulate_gaits,
)
from torchsoft.telemetry.waterfall import Waterfall

CURVES = {"best": (230, 90, 40), "median": (60, 120, 220), "age_zero": (90, 170, 90)}
# The fitness plots' y ranges reach a round number above HEADROOM x the highest value, so
# that the best curve stays clear of the top edge.
HEADROOM = 1.1
# treatments.rrd: each treatment's median between thin lines of its lowest and highest trial
SPREAD = ("lowest", "highest")
CURVE_NAMES = {"best": "best", "median": "median survivor", "age_zero": "age-0 mean"}
# Treatment colours in treatments.rrd (trials of one treatment share it, lighter by trial).
TREATMENT_RGB = [(230, 90, 40), (60, 120, 220), (90, 170, 90), (150, 90, 200),
                 (200, 160, 30), (40, 170, 180)]
TREATMENTS_FILE = "treatments"
# Its own application: Rerun keeps one active blueprint per application id.
TREATMENTS_APP = "torchsoft-treatments"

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


class TrialRecordings:
    """One Rerun recording per trial, saved to ``run_dir/<name>.rrd``.

    Args:
        run_dir: where the ``.rrd`` files go.
        seeds: [T] the trial seeds.
        sim: the evaluation settings (gaits are re-simulated with them).
        settings: what to log.
        viewer: 'none', 'spawn' or 'web' (see :mod:`torchsoft.telemetry.viewer`).
        grid: R, the robots' voxels per side, and generations: the run's length; they
            frame the 3D cameras (see :func:`torchsoft.telemetry.layout.blueprint`).
        names: [T] file stems, recording ids and names; default ``trial-<seed>``.
        treatments: [T] each trial's treatment label; with more than one label, the run
            also gets ``treatments.rrd``.
    """

    def __init__(self, run_dir: str | os.PathLike, seeds: list[int] | tuple[int, ...],
                 sim: ts.SimConfig, settings: RecordingSettings | None = None,
                 viewer: str = "none", grid: int | None = None,
                 generations: int | None = None,
                 names: list[str] | tuple[str, ...] | None = None,
                 treatments: list[str] | tuple[str, ...] | None = None) -> None:
        self.seeds = tuple(int(s) for s in seeds)
        names = [f"trial-{s}" for s in self.seeds] if names is None else list(names)
        self.sim, self.settings = sim, settings or RecordingSettings()
        self._live = viewer != "none"
        paths = [Path(run_dir) / f"{name}.rrd" for name in names]
        self.treatments = tuple(treatments or ())
        # each recording's views name it: "morph-t0, trial 3" (a run of several treatments)
        titles = [f"{x}, trial {s}" if len(set(self.treatments)) > 1 else f"trial {s}"
                  for x, s in zip(self.treatments or [""] * len(self.seeds), self.seeds,
                                  strict=True)]
        # A headless recording's one blueprint is written at its end (close), when the
        # fitness view's range is known; a live viewer gets one now.
        self._layouts = (grid, generations, titles)
        self._lanes = self._lane_count(generations)
        self._lane_length = 0.75 * float(self.sim.cycles)  # voxels: a fair walker's pace
        self._curve_span = [[np.inf, -np.inf] for _ in titles]  # per trial, as sent
        self.streams = open_streams(paths, names, [self._layout(grid, generations, title)
                                                   for title in titles]
                                    if self._live else None, viewer)
        labels = list(dict.fromkeys(self.treatments))  # in order of appearance
        self.compare: rr.RecordingStream | None = None
        if len(labels) > 1:
            # Its one blueprint, with a fitness scale shared by every treatment's view,
            # can only be written once the scale is known: at the end (close). A live
            # viewer gets a provisional one now.
            (self.compare,) = open_streams(
                [Path(run_dir) / f"{TREATMENTS_FILE}.rrd"], [TREATMENTS_FILE],
                treatments_blueprint(labels, generations) if self._live else None, viewer,
                app_id=TREATMENTS_APP)
            self.compare.send_recording_name(f"{TREATMENTS_FILE}: {', '.join(labels)}")
            self._span = [np.inf, -np.inf]  # the lowest and highest best fitness sent
            self._log_treatment_styles(labels)
        self.waterfalls = [Waterfall(generations) for _ in self.streams]
        for stream, name, waterfall in zip(self.streams, names, self.waterfalls, strict=True):
            stream.send_recording_name(name)
            for name, rgb in CURVES.items():
                stream.log(f"fitness/{name}", rr.SeriesLines(names=CURVE_NAMES[name],
                                                             colors=rgb, widths=2.0),
                           static=True)
            waterfall.log_static(stream)
            pareto.log_static(stream)
            # A style alone draws nothing (no half sizes), so nothing shows before data.
            stream.log("best/morphology", rr.Boxes3D.from_fields(fill_mode="solid"),
                       static=True)
        self._buffer: list[dict[str, np.ndarray]] = []
        self._last_flush = time.monotonic()
        # Replayable events: best-morphology changes and gaits (kept for resume).
        self.best_ids = np.full(len(self.seeds), -1, dtype=np.int64)
        self.events: list[dict] = []
        # Where each trial's next gait lane goes (columns of lanes, from the origin).
        self._columns = [LaneColumns(self.sim.voxel_size, self.sim.world) for _ in self.seeds]
        self._char = (lane_label_char(grid, self._lanes, self._lane_length, self.sim.voxel_size)
                      if grid is not None and self._lanes else LABEL_CHAR)

    def _layout(self, grid: int | None, generations: int | None, title: str = "",
                fitness_range: tuple[float, float] | None = None,
                lanes_drawn: tuple[float, float, float] | None = None):
        """The blueprint of the recording called ``title``, its gait camera framed on the
        lanes drawn, or before they are, sized for the gaits this run will log."""
        return blueprint(self.sim.voxel_size, grid, self._lanes, self._lane_length,
                         title=title, fitness_range=fitness_range, lanes_drawn=lanes_drawn,
                         generations=generations)

    def _lane_count(self, generations: int | None) -> int:
        """The gait lanes this run will log (0: unknown or none)."""
        every, lanes = self.settings.gait_every, 0
        if generations is not None and self.settings.gait_frames > 0:
            lanes = 1 if every <= 0 else generations // every + 1 + (generations % every > 0)
        return lanes

    def _log_treatment_styles(self, labels: list[str]) -> None:
        for k, label in enumerate(labels):
            rgb = np.array(TREATMENT_RGB[k % len(TREATMENT_RGB)], dtype=np.float64)
            self.compare.log(f"median/{label}", rr.SeriesLines(
                names=label, colors=rgb.astype(np.uint8), widths=2.5), static=True)
            pale = (rgb + (255 - rgb) * 0.45).astype(np.uint8)  # the spread over its trials
            for end in SPREAD:
                self.compare.log(f"median/{label}/{end}", rr.SeriesLines(
                    names=f"{label} {end} trial", colors=pale, widths=1.0), static=True)
            mine = [t for t, x in enumerate(self.treatments) if x == label]
            for j, t in enumerate(mine):
                light = rgb + (255 - rgb) * 0.55 * j / max(len(mine) - 1, 1)
                self.compare.log(f"best/{label}/trial-{self.seeds[t]}", rr.SeriesLines(
                    names=f"{label} trial {self.seeds[t]}", colors=light.astype(np.uint8),
                    widths=1.5), static=True)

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
            self._log_events(g, np.asarray(best_ids, dtype=np.int64), champions, rows)
        if (len(self._buffer) >= self.settings.flush_every
                or (self._live
                    and time.monotonic() - self._last_flush >= self.settings.flush_s)):
            self.flush()

    def _gait_due(self, g: int) -> bool:
        every = self.settings.gait_every
        return every > 0 and self.settings.gait_frames > 0 and g % every == 0

    def _log_events(self, g: int, best_ids: np.ndarray, champions: Champions,
                    rows: dict[str, np.ndarray]) -> None:
        changed = best_ids != self.best_ids
        gait = self._gait_due(g)
        if not (changed.any() or gait):
            return
        robots = champions()
        material = robots.material.cpu().numpy().astype(np.uint8)  # [T, X, Y, Z]
        for t in np.flatnonzero(changed):
            mine = rows["id"][t] == best_ids[t]
            fitness = float(rows["fitness"][t][mine][0]) if mine.any() else float("nan")
            touch = {} if robots.synapses is None else {"touch": floor_contacts(material[t])}
            self._event({"kind": "best", "generation": g, "trial": int(t),
                         "id": int(best_ids[t]), "fitness": fitness, "material": material[t],
                         **touch})
        self.best_ids = best_ids.copy()
        if gait:
            self.log_gait(g, robots)

    def log_gait(self, generation: int, robots: ts.Robots) -> None:
        """Re-simulate [T] champions and log their gaits under ``gait/gen-<g>``."""
        self._event({"kind": "gait", "generation": int(generation),
                     "material": robots.material.cpu().numpy().astype(np.uint8),
                     "phase": robots.phase.cpu().numpy(),
                     "frequency": robots.frequency.cpu().numpy(),
                     **({} if robots.synapses is None
                        else {"synapses": robots.synapses.cpu().numpy()})})

    def finish(self, generation: int, champions: Champions) -> None:
        """The final gait (unless one was logged at this generation)."""
        if not self._gait_due(generation) and self.settings.gait_frames > 0:
            self.log_gait(generation, champions())

    def _event(self, event: dict) -> None:
        self.events.append(event)
        self._send_event(event)

    def _send_event(self, e: dict) -> None:
        g = e["generation"]
        # Also at sim_time 0: on that timeline the latest best (the run's last) shows.
        index = generation_rows([g])
        voxel = self.sim.voxel_size
        if e["kind"] == "best":
            centers, half_sizes, colors = morphology_boxes(e["material"], voxel)
            stream = self.streams[e["trial"]]
            stream.send_columns("best/morphology", indexes=index,
                                columns=rr.Boxes3D.columns(
                                    centers=centers, half_sizes=half_sizes, colors=colors,
                                ).partition([len(centers)]))
            if "touch" in e:  # controller 'neural': the voxels whose touch sensors read +1
                pads = touch_pads(e["material"], voxel)
                stream.send_columns("best/touch", indexes=index, columns=rr.Boxes3D.columns(
                    centers=pads[0], half_sizes=pads[1], colors=pads[2],
                ).partition([len(pads[0])]))
            x, y, z = e["material"].shape
            top = np.array([[0.5 * x * voxel, 0.5 * y * voxel, (z + 0.5 * max(x, y)) * voxel]])
            text = f"id {e['id']}, fitness {e.get('fitness', float('nan')):.2f}, generation {g}"
            stream.send_columns("best/label", indexes=index, columns=rr.Points3D.columns(
                positions=top, labels=[text], radii=[0.0], show_labels=[True]))
            return
        robots = ts.Robots(material=_t(e["material"]).long(), phase=_t(e["phase"]),
                           frequency=_t(e["frequency"]),
                           synapses=_t(e["synapses"]) if "synapses" in e else None)
        res = simulate_gaits(robots, self.sim, self.settings.gait_frames)
        # the k-th gait's colour, for its lane label and its distance curve alike
        rgb = gait_color(sum(ev["kind"] == "gait" for ev in self.events) - 1)
        for t, stream in enumerate(self.streams):
            gait = read_gait(res, t, robots, self.sim)
            label = gait_label(g, float(res.fitness[t]))
            lane = self._columns[t].place(gait, label, self._char)
            send_gait(stream, f"gait/gen-{g:06d}", gait, lane, voxel, generation=g,
                      label=label, label_rgb=rgb, char=self._char, world=self.sim.world)
            # How far it has come, on sim_time only (the generation timeline has the curves).
            travel = (lane.place(gait.com)[:, 0] - lane.origin[0]) / voxel  # [F]
            stream.log(f"fitness/gait-{g:06d}", rr.SeriesLines(
                names=f"gait of generation {g}", colors=[rgb], widths=1.5), static=True)
            stream.send_columns(f"fitness/gait-{g:06d}",
                                indexes=[rr.TimeColumn("sim_time", duration=gait.time)],
                                columns=rr.Scalars.columns(scalars=travel))

    # -- buffered per-generation columns ---------------------------------------------

    def flush(self) -> None:
        """Send the buffered generations, one column chunk per entity and trial."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        gens = np.array([b["generation"] for b in self._buffer], dtype=np.int64)  # [G]
        best = []  # T x [G]
        for t, stream in enumerate(self.streams):
            best.append(self._send_curves(stream, self.waterfalls[t], self._curve_span[t],
                                          gens, [
                {k: v[t] if k != "generation" else v for k, v in b.items()}
                for b in self._buffer]))
        if self.compare is not None:
            self._send_treatments(gens, np.stack(best))
        self._buffer = []

    def _send_treatments(self, gens: np.ndarray, best: np.ndarray) -> None:
        """Every trial's best curve and each treatment's median of them ([T, G] best)."""
        _widen(self._span, best)
        for t, label in enumerate(self.treatments):
            ok = np.isfinite(best[t])
            if ok.any():
                self.compare.send_columns(
                    f"best/{label}/trial-{self.seeds[t]}",
                    indexes=[rr.TimeColumn("generation", sequence=gens[ok])],
                    columns=rr.Scalars.columns(scalars=best[t][ok]))
        for label in dict.fromkeys(self.treatments):
            mine = best[[t for t, x in enumerate(self.treatments) if x == label]]  # [K, G]
            ok = np.isfinite(mine).all(axis=0)
            if ok.any():
                index = [rr.TimeColumn("generation", sequence=gens[ok])]
                for entity, values in ((f"median/{label}", np.median(mine[:, ok], axis=0)),
                                       (f"median/{label}/lowest", mine[:, ok].min(axis=0)),
                                       (f"median/{label}/highest", mine[:, ok].max(axis=0))):
                    self.compare.send_columns(entity, indexes=index,
                                              columns=rr.Scalars.columns(scalars=values))

    def _send_curves(self, stream: rr.RecordingStream, waterfall: Waterfall, span: list,
                     gens: np.ndarray, rows: list[dict]) -> np.ndarray:
        """Send one trial's buffered generations, widening ``span`` ([lowest, highest]
        value sent) to hold them; returns its [G] best fitness."""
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
                _widen(span, v[ok])
                stream.send_columns(f"fitness/{name}",
                                    indexes=[rr.TimeColumn("generation", sequence=gens[ok])],
                                    columns=rr.Scalars.columns(scalars=v[ok]))
        every = self.settings.waterfall_every
        snap = [i for i, g in enumerate(gens) if every > 0 and g % every == 0]
        if not snap:
            return np.asarray(curves["best"], dtype=np.float64)
        survivors = [rows[i] for i in snap]
        waterfall.send(stream, gens[snap], survivors)
        pareto.send_pareto(stream, gens[snap], survivors)
        return np.asarray(curves["best"], dtype=np.float64)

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
        # the blueprints, with y ranges that hold the curves sent (now known)
        grid, generations, titles = self._layouts
        for stream, title, span, columns in zip(self.streams, titles, self._curve_span,
                                                self._columns, strict=True):
            drawn = tuple(columns.extent) if columns.count else None
            stream.send_blueprint(self._layout(grid, generations, title, _y_range(span),
                                               drawn), make_active=True, make_default=True)
        if self.compare is not None:  # one y range for every treatment's view
            self.compare.send_blueprint(treatments_blueprint(
                list(dict.fromkeys(self.treatments)), generations,
                fitness_range=_y_range(self._span)), make_active=True, make_default=True)
        for stream in [*self.streams, *([self.compare] if self.compare is not None else [])]:
            stream.flush()
            stream.disconnect()
        self.streams, self.compare = [], None


def _t(x: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(x))


def _widen(span: list[float], values: np.ndarray) -> None:
    """Widen ``span`` ([lowest, highest]) in place to hold the finite ``values``."""
    finite = values[np.isfinite(values)]
    if finite.size:
        span[0], span[1] = min(span[0], float(finite.min())), max(span[1], float(finite.max()))


def _y_range(span: list[float]) -> tuple[float, float] | None:
    """A fitness plot's y range holding ``span``, to a round number above HEADROOM x its
    highest value (None: nothing was sent)."""
    if not np.isfinite(span).all():
        return None
    return fitness_range(span[0], HEADROOM * span[1])
