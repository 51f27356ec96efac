"""The blueprint stored in every recording: what a ``trial-<seed>.rrd`` opens to.

Two rows. Top: the fitness curves, the rainbow waterfall and the Pareto front. Bottom:
the best morphology and the champions' gaits, one lane each. The time panel is pinned to
the ``generation`` timeline and follows its end, so a finished file opens on the last
generation with every view filled; switch to ``sim_time`` to play the gaits. 3D views
draw a floor grid of one voxel per line, and the Pareto view is framed to its axes box.
"""

from __future__ import annotations

import math

import rerun.blueprint as rrb

from torchsoft.telemetry import pareto
from torchsoft.telemetry.voxels import LANE_GAP

MATERIALS = "red muscle, cyan passive, grey hard"
FITNESS_KEY = "fitness: best (orange), median survivor (blue), age-0 mean (green)"


def blueprint(voxel_size: float = 0.01, grid: int | None = None, lanes: int = 0,
              lane_length: float = 0.0) -> rrb.Blueprint:
    """The layout.

    Args:
        voxel_size: metres (the floor grid's spacing).
        grid: R, voxels per side: frames the best-morphology camera on the R x R x R box
            (``None``: the viewer frames it).
        lanes: gait lanes expected, and lane_length: their expected length in voxels; with
            ``grid`` they frame the gait camera (0: the viewer frames it).
    """
    everything = rrb.VisibleTimeRange("generation", start=rrb.TimeRangeBoundary.infinite(),
                                      end=rrb.TimeRangeBoundary.cursor_relative())
    floor = rrb.LineGrid3D(visible=True, spacing=voxel_size, color=(200, 200, 200, 255))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                # The key is in the title: a legend in any corner covers some curve.
                rrb.TimeSeriesView(origin="/fitness", name=FITNESS_KEY,
                                   plot_legend=rrb.PlotLegend(visible=False)),
                rrb.TimeSeriesView(origin="/waterfall",
                                   name="rainbow waterfall (colour: morphology)",
                                   plot_legend=rrb.PlotLegend(visible=False),
                                   time_ranges=everything),
                rrb.Spatial2DView(origin="/pareto", name="age-fitness Pareto front",
                                  visual_bounds=rrb.VisualBounds2D(x_range=pareto.BOUNDS_X,
                                                                   y_range=pareto.BOUNDS_Y)),
            ),
            rrb.Horizontal(
                rrb.Spatial3DView(origin="/best", name=f"best morphology ({MATERIALS})",
                                  line_grid=floor, eye_controls=box_eye(grid, voxel_size)),
                rrb.Spatial3DView(origin="/gait",
                                  name="champion gaits, one lane each; play them on sim_time",
                                  line_grid=floor,
                                  eye_controls=lanes_eye(grid, lanes, lane_length, voxel_size)),
                column_shares=[1, 2],
            ),
        ),
        rrb.TimePanel(timeline="generation", play_state="following", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def box_eye(grid: int | None, voxel_size: float) -> rrb.EyeControls3D | None:
    """An orbit camera on the R x R x R box, from the front left and above, far enough
    that the whole box and its label fit a short, wide panel."""
    if grid is None:
        return None
    side = grid * voxel_size
    target = (0.5 * side, 0.5 * side, 0.4 * side)
    position = (target[0] + 1.6 * side, target[1] - 2.6 * side, target[2] + 1.9 * side)
    return rrb.EyeControls3D(position=position, look_target=target, eye_up=(0, 0, 1))


def lanes_eye(grid: int | None, lanes: int, length: float,
               voxel_size: float) -> rrb.EyeControls3D | None:
    """A camera from the side of the lanes (travel runs left to right), 60 degrees up, far
    enough for ``lanes`` lanes of ``length`` voxels (an estimate: double-click the view to
    frame what is there)."""
    if grid is None or lanes <= 0:
        return None
    across = lanes * (grid + LANE_GAP) * voxel_size  # lanes stack along +y
    along = (length + grid + 6) * voxel_size  # from the labels to past the end
    target = (0.5 * along - (0.5 * grid + 5) * voxel_size, 0.55 * across, 0.0)
    distance = max(0.9 * along, 1.3 * across, 5 * grid * voxel_size)
    up, back = math.sin(math.radians(60)), math.cos(math.radians(60))
    position = (target[0], target[1] - back * distance, up * distance)
    return rrb.EyeControls3D(position=position, look_target=target, eye_up=(0, 0, 1))
