"""The age-fitness Pareto front of a generation as a small 2D chart with its own axes.

Selection ranks by (age down, fitness up) (docs/design.md). Age runs to the generation
count and fitness to a few voxel lengths, so each generation is drawn in the chart box of
:mod:`torchsoft.telemetry.chart` on its own scales: age from 0 to a round number above
the oldest survivor, fitness from min(0, worst) to a round number above the best. Each
point carries a hidden label with its individual id, fitness, age and morphology, which
the viewer shows when the point is hovered (its coordinates there are the box's, not the
data's). Rows also sit at ``sim_time`` 0, so that the last front shows on that timeline
too.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from torchsoft.palette import morph_colors
from torchsoft.telemetry.chart import (
    Scale,
    fitness_range,
    generation_rows,
    log_axes,
    log_label_style,
    nice_ceil,
    point_labels,
)

# mid-grey: it reads on the desktop viewer's dark theme and on a light one
FRONT_RGB = (140, 140, 140)


def pareto_front(age: np.ndarray, fitness: np.ndarray) -> np.ndarray:
    """[N] bool: not dominated in (younger-or-equal age, higher-or-equal fitness).

    Individual i dominates j when age_i <= age_j and fitness_i >= fitness_j, one strictly.
    Sorting by age, then fitness descending, the front are the points whose fitness beats
    every younger (or equally old and fitter) point's: one cumulative maximum.
    """
    order = np.lexsort((-fitness, age))  # [N]
    f = fitness[order]
    prev = np.concatenate([[-np.inf], np.maximum.accumulate(f)[:-1]])
    on = f > prev
    out = np.zeros(len(age), dtype=bool)
    out[order] = on
    return out


def staircase(front: np.ndarray) -> np.ndarray:
    """[2K-1, 2] the step line through [K, 2] front points sorted by age: each fitness
    holds until the next, older and fitter point."""
    if len(front) < 2:
        return front
    corners = np.stack([front[1:, 0], front[:-1, 1]], axis=1)  # [K-1, 2]
    out = np.empty((2 * len(front) - 1, 2))
    out[0::2], out[1::2] = front, corners
    return out


def axis_ranges(age: np.ndarray, fitness: np.ndarray) -> tuple[float, float, float]:
    """(age_max, fitness_lo, fitness_hi) of one generation's axes."""
    age_max = nice_ceil(max(float(age.max(initial=0.0)), 1.0))
    lo, hi = fitness_range(float(fitness.min(initial=0.0)), float(fitness.max(initial=0.0)))
    return age_max, lo, hi


def scale(ranges: tuple[float, float, float]) -> Scale:
    age_max, lo, hi = ranges
    return Scale(0.0, age_max, lo, hi)


def to_plot(age: np.ndarray, fitness: np.ndarray, ranges: tuple[float, float, float]):
    """[N, 2] plot positions of (age, fitness) in the box (y down: fitter is up)."""
    return scale(ranges).to_box(age, fitness)


def axis_labels(ranges: tuple[float, float, float]) -> tuple[np.ndarray, list[str]]:
    """[K, 2] anchor positions and K texts: ticks at 0, 1/2 and 1 of each axis, and titles."""
    age_max = ranges[0]
    middle = math.floor(0.5 * age_max)  # ages are whole generations
    ticks = (0.0, float(middle), age_max) if 0 < middle < age_max else (0.0, age_max)
    return scale(ranges).labels(ticks, "age (generations)")


def send_pareto(stream: rr.RecordingStream, gens: np.ndarray, rows: list[dict],
                entity: str = "pareto") -> None:
    """Log each generation's survivors and front, and the tick labels where they change
    (the first generation of a call always), as column chunks.

    Args:
        stream: the recording.
        gens: [G] generations.
        rows: G dicts of [M] arrays ``id``, ``age``, ``fitness``, ``morph_id``,
            ``survived``.
    """
    points, colors, lengths, fronts, label_gens, label_pos, label_text = ([] for _ in range(7))
    hover = []
    previous = None
    for g, r in zip(gens, rows, strict=True):
        keep = r["survived"] & np.isfinite(r["fitness"])
        age, fit = r["age"][keep].astype(np.float64), r["fitness"][keep].astype(np.float64)
        ranges = axis_ranges(age, fit)
        xy = to_plot(age, fit, ranges)  # [N, 2]
        points.append(xy)
        colors.append(morph_colors(r["morph_id"][keep]))
        hover += point_labels(r["id"][keep], fit, age, r["morph_id"][keep])
        lengths.append(len(xy))
        front = xy[pareto_front(age, fit)]
        fronts.append(staircase(front[np.argsort(front[:, 0], kind="stable")]))
        if ranges != previous:  # tick labels only where the scales change
            pos, text = axis_labels(ranges)
            label_gens.append(g)
            label_pos.append(pos)
            label_text += text
            previous = ranges
    index = generation_rows(gens)
    stream.send_columns(f"{entity}/population", indexes=index,
                        columns=rr.Points2D.columns(
                            positions=np.concatenate(points), colors=np.concatenate(colors),
                            labels=hover).partition(lengths))
    stream.send_columns(f"{entity}/front", indexes=index,
                        columns=rr.LineStrips2D.columns(strips=fronts))
    k = len(label_pos[0])
    stream.send_columns(f"{entity}/labels",
                        indexes=generation_rows(label_gens),
                        columns=rr.Points2D.columns(positions=np.concatenate(label_pos),
                                                    labels=label_text).partition(
                                                        [k] * len(label_gens)))


def log_static(stream: rr.RecordingStream, entity: str = "pareto") -> None:
    """The parts that never change: styles and the axis lines."""
    # Hidden labels: the hover card shows them; drawn, 25 would bury the plot.
    stream.log(f"{entity}/population", rr.Points2D.from_fields(radii=0.025, show_labels=False),
               static=True)
    stream.log(f"{entity}/front", rr.LineStrips2D.from_fields(colors=FRONT_RGB, radii=0.006),
               static=True)
    log_label_style(stream, f"{entity}/labels")
    log_axes(stream, entity)
