"""Charts in Rerun's 2D view: a fixed ``WIDTH`` x ``HEIGHT`` box with round axis ranges,
tick labels and titles drawn outside it.

Rerun's 2D view has no axes and one scale for x and y, and its y axis points down, so a
chart of (age or generation, fitness) would be flat and upside down in data units. The
Pareto front and the rainbow waterfall are therefore drawn in this box instead, with the
data mapped onto it by :class:`Scale`. Points keep their data in a hidden label, which
the viewer shows on hover.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import rerun as rr

WIDTH, HEIGHT = 2.2, 1.0
# What the 2D view shows: the box plus room for tick labels and axis titles.
BOUNDS_X, BOUNDS_Y = (-0.25, WIDTH + 0.1), (-0.26, HEIGHT + 0.24)
# The y axis title's anchor: above the box, clear of a point at the top (a label's box is
# about 0.08 tall at the view's framing).
TITLE_Y = -0.16
# mid-greys that read on the desktop viewer's dark theme and on a light one
AXIS_RGB, LABEL_RGB = (150, 150, 150), (150, 150, 150)
AXES = np.array([[0.0, 0.0], [0.0, HEIGHT], [WIDTH, HEIGHT]])  # the L of the two axes
FITNESS_TITLE = "fitness (voxel lengths)"


def nice_ceil(x: float) -> float:
    """The smallest of 1, 1.5, 2, 2.5, 3, 4, 5, 6, 8 x 10^k that is >= x (x > 0): round
    axis ends whose halves are round too."""
    k = math.floor(math.log10(x))
    for m in (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0):
        if m * 10.0**k >= x * (1 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)  # pragma: no cover (10 x 10^k always fits)


def fitness_range(lowest: float, highest: float) -> tuple[float, float]:
    """(lo, hi) of a fitness axis holding [lowest, highest]: from min(0, a round number
    below the worst) to a round number above the best (1 when none is positive)."""
    lo = -nice_ceil(-lowest) if lowest < 0 else 0.0
    hi = nice_ceil(highest) if highest > 0 else 1.0
    return lo, hi


def generation_margin(generations: int) -> int:
    """Generations of margin either side of an axis of 0..G: 3%, at least one, so that the
    first and the newest generation stand clear of the borders."""
    return max(1, math.ceil(0.03 * generations))


def fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v - round(v)) < 1e-9 else f"{v:g}"


@dataclasses.dataclass(frozen=True)
class Scale:
    """The data ranges [x0, x1] and [y0, y1] mapped onto the box (y up in the data,
    down in the 2D view)."""

    x0: float
    x1: float
    y0: float
    y1: float

    def to_box(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """[N, 2] box positions of data points."""
        sx, sy, tx, ty = self.affine()
        return np.stack([np.asarray(x) * sx + tx, np.asarray(y) * sy + ty], axis=1)

    def affine(self) -> tuple[float, float, float, float]:
        """(sx, sy, tx, ty): box = data * s + t, as a transform of the data's entity."""
        sx = WIDTH / (self.x1 - self.x0)
        sy = -HEIGHT / (self.y1 - self.y0)
        return sx, sy, -self.x0 * sx, -self.y1 * sy

    def labels(self, x_ticks: tuple[float, ...], x_title: str,
               y_title: str = FITNESS_TITLE) -> tuple[np.ndarray, list[str]]:
        """[K, 2] anchors and K texts: ticks at ``x_ticks`` (data units) under the box, at
        y0, the middle and y1 left of it, and the two titles."""
        pos, text = [], []
        for v in x_ticks:
            pos.append((float(self.to_box([v], [self.y0])[0, 0]), HEIGHT + 0.07))
            text.append(fmt(v))
        for u in (0.0, 0.5, 1.0):
            pos.append((-0.1, (1.0 - u) * HEIGHT))
            text.append(fmt(self.y0 + u * (self.y1 - self.y0)))
        pos += [(0.5 * WIDTH, HEIGHT + 0.17), (0.1 * WIDTH, TITLE_Y)]
        text += [x_title, y_title]
        return np.asarray(pos), text


def generation_rows(gens) -> list[rr.TimeColumn]:
    """Indexes of rows at these generations and also at ``sim_time`` 0, so that on the
    gaits' timeline the latest row (the run's last) shows."""
    gens = np.asarray(gens, dtype=np.int64)
    return [rr.TimeColumn("generation", sequence=gens),
            rr.TimeColumn("sim_time", duration=np.zeros(len(gens)))]


def log_axes(stream: rr.RecordingStream, entity: str) -> None:
    """The chart's axis lines at ``entity/axes`` (static)."""
    stream.log(f"{entity}/axes", rr.LineStrips2D([AXES], colors=AXIS_RGB, radii=0.004),
               static=True)


def log_label_style(stream: rr.RecordingStream, path: str) -> None:
    """Tick labels and titles at ``path`` are drawn as text alone (static)."""
    stream.log(path, rr.Points2D.from_fields(radii=0.0, colors=LABEL_RGB, show_labels=True),
               static=True)


def point_labels(ids: np.ndarray, fitness: np.ndarray, age: np.ndarray,
                 morph: np.ndarray) -> list[str]:
    """[N] hover texts: who each point is, in the data's own units."""
    return [f"id {i}: fitness {f:.3g}, age {a:.0f} (morphology {short_morph(m)})"
            for i, f, a, m in zip(ids, fitness, age, morph, strict=True)]


def short_morph(morph_id: int) -> str:
    """A morphology's id as six hex digits (its low 24 bits): enough to tell a
    generation's shapes apart by eye, where the full 64-bit hash has 19 digits."""
    return f"{int(morph_id) & 0xFFFFFF:06x}"
