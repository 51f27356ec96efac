"""The blueprints stored in the recordings: what a ``trial-<seed>.rrd`` opens to.

Two rows. Top: the fitness curves, the rainbow waterfall and the Pareto front. Bottom:
the best morphology and the champions' gaits, one lane each. The time panel is pinned to
the ``generation`` timeline and follows its end, so a file opens on its last generation
with every view filled. (Not paused: Rerun 0.41's blueprint has no time cursor, and a
viewer told to start paused starts at generation 0, as headless Chromium shows, even
when a paused blueprint is sent after the data. ``scripts/view.py`` opens recordings
paused at their last generation through the viewer's control API instead:
:mod:`torchsoft.telemetry.desktop`.) Switch to ``sim_time`` to play the gaits.

The waterfall and the treatments' plots span the run's generations with a margin either
side, and the fitness curves run from a margin before generation 0 to a margin past the
time cursor, so that the first and the newest generation stand clear of the borders; the
fitness curves have a legend of series names. The gait camera frames the lanes, in
columns of three (:class:`torchsoft.telemetry.voxels.LaneColumns`). Rerun's time-series
plots have no axis titles, so each view's name says what its axes are, short enough
for a 1280-pixel-wide window (:data:`TITLE_CHARS`). The waterfall and the Pareto
front are 2D charts with their own axes (:mod:`torchsoft.telemetry.chart`), each view
framed to its chart's box, and their points name the individual they are on hover. 3D
views draw a floor grid of one voxel per line.

A run of several treatments also writes ``treatments.rrd`` (:func:`treatments_blueprint`):
every trial's best fitness, one view per treatment side by side, and each treatment's
median over its trials in one view.
"""

from __future__ import annotations

import math

import rerun as rr
import rerun.blueprint as rrb

from torchsoft.telemetry import chart
from torchsoft.telemetry.voxels import (
    LABEL_CHAR,
    LANE_GAP,
    LANES_PER_COLUMN,
    VIEW_ELEVATION,
    gait_label,
    label_char,
    label_width,
    lane_grid,
)

MATERIALS = "red muscle, cyan passive, grey hard"
# The longest view name that fits a third of a 1280-pixel-wide window (with its icons).
TITLE_CHARS = 44
# (no "by generation": on sim_time the same view plays the gaits' distances)
FITNESS = "fitness (voxel lengths)"
WATERFALL = "waterfall: fitness, colour = morphology"
PARETO = "Pareto front: fitness by age"
BEST = f"best: {MATERIALS}"
# the bottom right view is two thirds wide: about twice TITLE_CHARS
GAITS = ("champion gaits (muscles: dark red contracted, pale expanded); "
         "sim_time plays them")


def blueprint(voxel_size: float = 0.01, grid: int | None = None, lanes: int = 0,
              lane_length: float = 0.0, title: str = "",
              fitness_range: tuple[float, float] | None = None,
              lanes_drawn: tuple[float, float, float] | None = None,
              generations: int | None = None) -> rrb.Blueprint:
    """The layout of a trial's recording.

    Args:
        title: the recording's name (``morph-t0, trial 3``), which the fitness view's
            name opens with, so that the screen says which recording is open.
        fitness_range: the fitness view's y range, with room above the curves (known at
            the run's end, when a headless recording writes its blueprint); None: the
            viewer's own, which runs the best curve into the top edge.
        voxel_size: metres (the floor grid's spacing).
        grid: R, voxels per side: frames the best-morphology camera on the R x R x R box
            (``None``: the viewer frames it).
        lanes: gait lanes expected, and lane_length: their expected length in voxels; with
            ``grid`` they frame the gait camera (0: the viewer frames it).
        generations: the run's length, which sizes the margin past the fitness curves'
            newest generation (None: the viewer's range).
        lanes_drawn: the floor the lanes drawn cover (x low, x high, y high; metres,
            voxels.LaneColumns.extent): with ``grid`` it frames the gait camera instead.
    """
    gaits_eye = (gait_eye(lanes_drawn, grid, voxel_size)
                 if grid is not None and lanes_drawn is not None
                 else lanes_eye(grid, lanes, lane_length, voxel_size))
    everything = rrb.VisibleTimeRange("generation", start=rrb.TimeRangeBoundary.infinite(),
                                      end=rrb.TimeRangeBoundary.cursor_relative())
    floor = rrb.LineGrid3D(visible=True, spacing=voxel_size, color=(200, 200, 200, 255))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                # The x range ends a margin past the time cursor, not at a fixed generation:
                # the view is also where the gaits' distances play on sim_time, and a time
                # axis's range applies to whichever timeline is on.
                rrb.TimeSeriesView(origin="/fitness",
                                   name=f"{title}: {FITNESS}" if title else FITNESS,
                                   axis_x=cursor_axis(generations),
                                   axis_y=None if fitness_range is None
                                   else rrb.ScalarAxis(range=fitness_range),
                                   # The curves start low and rise: the top left is free.
                                   plot_legend=rrb.PlotLegend(corner="LeftTop",
                                                              visible=True)),
                # Every generation up to the cursor; on sim_time (rows at 0), all of them.
                rrb.Spatial2DView(origin="/waterfall", name=WATERFALL, visual_bounds=chart_box(),
                                  time_ranges=[everything, rrb.VisibleTimeRange(
                                      "sim_time", start=rrb.TimeRangeBoundary.infinite(),
                                      end=rrb.TimeRangeBoundary.infinite())]),
                rrb.Spatial2DView(origin="/pareto", name=PARETO, visual_bounds=chart_box()),
            ),
            rrb.Horizontal(
                rrb.Spatial3DView(origin="/best", name=BEST, line_grid=floor,
                                  eye_controls=box_eye(grid, voxel_size)),
                rrb.Spatial3DView(origin="/gait", name=GAITS, line_grid=floor,
                                  eye_controls=gaits_eye),
                column_shares=[1, 2],
            ),
        ),
        time_panel(),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def treatments_blueprint(labels: list[str], generations: int | None = None,
                         fitness_range: tuple[float, float] | None = None) -> rrb.Blueprint:
    """The layout of ``treatments.rrd``: a view of every trial's best fitness per treatment
    (``/best/<label>``), side by side, above one view of each treatment's median
    (``/median``). With ``fitness_range`` every view has that y range, so that equal
    heights are equal fitness across the treatments (the recording sends it again at its
    end, when the range is known)."""
    axis = generation_axis(generations)
    y = None if fitness_range is None else rrb.ScalarAxis(range=fitness_range)
    legend = rrb.PlotLegend(corner="LeftTop", visible=True)
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(*[rrb.TimeSeriesView(origin=f"/best/{label}",
                                                name=f"{label}: best fitness by generation",
                                                axis_x=axis, axis_y=y, plot_legend=legend)
                             for label in labels]),
            rrb.TimeSeriesView(origin="/median", name="best fitness (voxel lengths): each "
                               "treatment's median over its trials, thin lines its lowest and "
                               "highest trial", axis_x=axis, axis_y=y,
                               plot_legend=legend),
        ),
        time_panel(),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def chart_box() -> rrb.VisualBounds2D:
    """A 2D view framed to a chart (:mod:`torchsoft.telemetry.chart`)."""
    return rrb.VisualBounds2D(x_range=chart.BOUNDS_X, y_range=chart.BOUNDS_Y)


def time_panel() -> rrb.TimePanel:
    """Pinned to ``generation``, following its end (see the module docstring)."""
    return rrb.TimePanel(timeline="generation", play_state="following", state="collapsed")


def generation_axis(generations: int | None) -> rrb.TimeAxis | None:
    """The generations 0..G with a margin of 3% (at least one generation) either side."""
    if generations is None:
        return None
    margin = chart.generation_margin(generations)
    return rrb.TimeAxis(view_range=rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seq=-margin),
        end=rr.TimeRangeBoundary.absolute(seq=generations + margin)))


def cursor_axis(generations: int | None) -> rrb.TimeAxis | None:
    """From a margin before generation 0 to a margin past the time cursor (at the newest
    generation while the viewer follows), so that the curves end clear of the right edge.
    On ``sim_time`` the margins are nanoseconds: the gaits' distances are drawn up to the
    cursor as they play."""
    if generations is None:
        return None
    margin = chart.generation_margin(generations)
    return rrb.TimeAxis(view_range=rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seq=-margin),
        end=rr.TimeRangeBoundary.cursor_relative(seq=margin)))


def box_eye(grid: int | None, voxel_size: float) -> rrb.EyeControls3D | None:
    """An orbit camera on the R x R x R box, from the front left and above, far enough
    that the whole box and its label fit a short, wide panel."""
    if grid is None:
        return None
    side = grid * voxel_size
    target = (0.5 * side, 0.5 * side, 0.4 * side)
    position = (target[0] + 1.6 * side, target[1] - 2.6 * side, target[2] + 1.9 * side)
    return rrb.EyeControls3D(position=position, look_target=target, eye_up=(0, 0, 1))


def lanes_extent(grid: int, lanes: int, length: float, voxel_size: float,
                 char: float = LABEL_CHAR) -> tuple[float, float, float]:
    """The floor (x low, x high, y high; metres) that ``lanes`` lanes of ``length`` voxels
    are expected to cover, labels of ``char`` voxels per character included: columns of
    LANES_PER_COLUMN lanes (voxels.LaneColumns), each lane as deep as a body plus what its
    height hides behind it."""
    rows, columns = lane_grid(lanes)
    depth = grid * (1 + 1 / math.tan(math.radians(VIEW_ELEVATION))) + LANE_GAP
    room = 1 + label_width(gait_label(1000, 99.99), char)
    column = length + grid + LANE_GAP + room
    x_lo = -(room + 0.5 * grid) * voxel_size
    return x_lo, x_lo + columns * column * voxel_size, rows * depth * voxel_size


def gait_eye(extent: tuple[float, float, float], grid: int,
             voxel_size: float) -> rrb.EyeControls3D:
    """A camera from the side of the lanes (travel runs left to right), VIEW_ELEVATION up,
    far enough to hold the floor ``extent`` (x low, x high, y high; metres)."""
    x_lo, x_hi, y_hi = extent
    target = (0.5 * (x_lo + x_hi), 0.55 * y_hi, 0.0)
    distance = gait_distance(extent, grid, voxel_size)
    up, back = math.sin(math.radians(VIEW_ELEVATION)), math.cos(math.radians(VIEW_ELEVATION))
    position = (target[0], target[1] - back * distance, up * distance)
    return rrb.EyeControls3D(position=position, look_target=target, eye_up=(0, 0, 1))


def gait_distance(extent: tuple[float, float, float], grid: int, voxel_size: float) -> float:
    """How far the gait camera stands to hold ``extent`` in a wide panel."""
    x_lo, x_hi, y_hi = extent
    # measured on 1280x800 and 1920x1080 screenshots: the lanes fill about 80% of the
    # panel's width, or 70% of its height
    return max(0.5 * (x_hi - x_lo), 1.4 * y_hi, 3 * grid * voxel_size)


def lane_label_char(grid: int, lanes: int, length: float, voxel_size: float) -> float:
    """Voxels per character of the lane labels under the camera that frames ``lanes``
    lanes (voxels.label_char), against its framing of one full column."""
    reference = gait_distance(lanes_extent(grid, LANES_PER_COLUMN, length, voxel_size),
                              grid, voxel_size)
    distance = gait_distance(lanes_extent(grid, lanes, length, voxel_size), grid, voxel_size)
    return label_char(distance / reference)


def lanes_eye(grid: int | None, lanes: int, length: float,
              voxel_size: float) -> rrb.EyeControls3D | None:
    """The gait camera for ``lanes`` lanes of about ``length`` voxels, before they are
    drawn (an estimate: a headless recording frames the lanes it drew at its end;
    double-click the view to frame what is there)."""
    if grid is None or lanes <= 0:
        return None
    char = lane_label_char(grid, lanes, length, voxel_size)
    return gait_eye(lanes_extent(grid, lanes, length, voxel_size, char), grid, voxel_size)
