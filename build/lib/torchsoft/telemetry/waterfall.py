"""The rainbow waterfall (Cheney et al. 2018, fig. 4): every survivor's fitness each
generation, one stable random colour per morphology (:func:`torchsoft.palette.morph_colors`),
as a 2D chart (:mod:`torchsoft.telemetry.chart`) whose points say who they are on hover.

``waterfall/points`` holds each generation's survivors in data units (generation,
fitness), with a hidden label each (individual id, fitness, age, morphology); the view
shows every generation up to the time cursor. A transform on the same entity maps the
data onto the chart box, and is re-logged whenever the axes grow (a round number above
the best fitness so far, and the run's length), so earlier points move with the axes
instead of being logged again. The tick labels of each scale are their own entity,
``waterfall/ticks/<k>``, moved out of sight when the next scale takes over. Every row also sits at
``sim_time`` 0, so the whole waterfall shows on that timeline too (where the gaits play).

Archetype, chosen by measuring (``tests/telemetry/bench_waterfall.py``): one entity for
all survivors, whose colours change from row to row. An entity per morphology (the
obvious alternative) gives tens of thousands of entities and chunks, a file several times
larger and a slower viewer. A time-series view of the same points (the first version)
has real axes, but its hover shows only a series' slot index, and it is empty on
``sim_time``.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from torchsoft.palette import morph_colors
from torchsoft.telemetry.chart import (
    Scale,
    fitness_range,
    generation_margin,
    generation_rows,
    log_axes,
    log_label_style,
    nice_ceil,
    point_labels,
)

POINT_SIZE = 2.0  # ui points (radius): the same size at any zoom or scale
# Where old tick labels go. A Clear would not hide them: the view's range query over
# every generation up to the cursor shows rows from before a clear (Rerun 0.41).
AWAY = (0.0, 1.0e4, 0.0)


class Waterfall:
    """One trial's waterfall: the axes so far, and how to send more generations.

    Args:
        generations: the run's length, the x axis (``None``, or a run that goes past it:
            a round number above the latest generation).
        entity: the chart's entity path.
    """

    def __init__(self, generations: int | None = None, entity: str = "waterfall") -> None:
        self.generations, self.entity = generations, entity
        self.scale: Scale | None = None
        self.ticks = -1  # the current tick labels' entity number
        self._lowest, self._highest = 0.0, 0.0

    def log_static(self, stream: rr.RecordingStream) -> None:
        """The styles and the axis lines."""
        # Hidden labels: the hover card shows them; drawn, they would bury the chart.
        stream.log(f"{self.entity}/points", rr.Points2D.from_fields(
            radii=rr.Radius.ui_points(POINT_SIZE), show_labels=False), static=True)
        log_axes(stream, self.entity)

    def axes(self, generation: int) -> tuple[int, Scale]:
        """(G, scale): the x axis's last generation, and the scale that holds every point
        so far and generation ``generation``."""
        g = self.generations
        if g is None or generation > g:
            g = int(nice_ceil(max(generation, 1)))
        m = generation_margin(g)
        lo, hi = fitness_range(self._lowest, self._highest)
        return g, Scale(-m, g + m, lo, hi)

    def send(self, stream: rr.RecordingStream, gens: np.ndarray, rows: list[dict]) -> None:
        """Log G generations of survivors, one column chunk per entity.

        Args:
            stream: the recording.
            gens: [G] generations, increasing.
            rows: G dicts of [M] arrays ``id``, ``age``, ``fitness``, ``morph_id``,
                ``survived`` (non-finite fitness is left out).
        """
        xy, colors, labels, lengths = [], [], [], []
        changes: list[tuple[int, int, Scale]] = []
        for g, r in zip(gens, rows, strict=True):
            keep = r["survived"] & np.isfinite(r["fitness"])
            fit = r["fitness"][keep].astype(np.float64)
            if fit.size:
                self._lowest = min(self._lowest, float(fit.min()))
                self._highest = max(self._highest, float(fit.max()))
            end, scale = self.axes(int(g))
            if scale != self.scale:
                changes.append((int(g), end, scale))
                self.scale = scale
            xy.append(np.stack([np.full(fit.size, float(g)), fit], axis=1))
            colors.append(morph_colors(r["morph_id"][keep]))
            labels += point_labels(r["id"][keep], fit, r["age"][keep], r["morph_id"][keep])
            lengths.append(int(fit.size))
        stream.send_columns(f"{self.entity}/points", indexes=generation_rows(gens),
                            columns=rr.Points2D.columns(
                                positions=np.concatenate(xy), colors=np.concatenate(colors),
                                labels=labels).partition(lengths))
        if not changes:
            return
        at = np.array([g for g, _, _ in changes], dtype=np.int64)
        affine = np.array([s.affine() for _, _, s in changes])  # [K, 4]
        stream.send_columns(f"{self.entity}/points", indexes=generation_rows(at),
                            columns=rr.Transform3D.columns(
                                scale=np.stack([affine[:, 0], affine[:, 1],
                                                np.ones(len(at))], axis=1),
                                translation=np.stack([affine[:, 2], affine[:, 3],
                                                      np.zeros(len(at))], axis=1)))
        for g, end, scale in changes:
            self._send_ticks(stream, g, end, scale)

    def _send_ticks(self, stream: rr.RecordingStream, g: int, end: int, scale: Scale) -> None:
        if self.ticks >= 0:  # the old labels move out of sight where the new ones come
            stream.send_columns(f"{self.entity}/ticks/{self.ticks}",
                                indexes=generation_rows([g]),
                                columns=rr.Transform3D.columns(translation=[AWAY]))
        self.ticks += 1
        pos, text = scale.labels((0.0, float(end // 2), float(end)), "generation")
        path = f"{self.entity}/ticks/{self.ticks}"
        log_label_style(stream, path)
        stream.send_columns(path, indexes=generation_rows([g]), columns=rr.Points2D.columns(
            positions=pos, labels=text).partition([len(text)]))
