"""The pieces the viewer draws: material palette, muscle shading, gait lanes, Pareto axes."""

import math

import numpy as np
import pytest

import torchsoft as ts
from torchsoft.palette import MATERIAL_RGB, material_colors, muscle_shade
from torchsoft.telemetry import chart, pareto
from torchsoft.telemetry.voxels import LANE_GAP, Gait, expansion, lane_for
from torchsoft.types import HARD, MUSCLE, PASSIVE


def test_materials_have_distinct_colours_and_bad_codes_are_named():
    grid = np.array([[PASSIVE, MUSCLE], [HARD, MUSCLE]])
    c = material_colors(grid)
    assert c.shape == (2, 2, 3) and c.dtype == np.uint8
    assert (c[0, 1] == MATERIAL_RGB[MUSCLE]).all() and (c[1, 1] == c[0, 1]).all()
    assert len({tuple(c[0, 0]), tuple(c[0, 1]), tuple(c[1, 0])}) == 3
    r, g, b = (int(v) for v in c[0, 1])
    assert r > 2 * max(g, b)  # muscle is red
    r, g, b = (int(v) for v in c[0, 0])
    assert min(g, b) > 2 * r  # passive is cyan
    with pytest.raises(ValueError, match="material"):
        material_colors(np.array([5]))


def test_muscle_shade_brightens_with_expansion_and_rests_at_the_muscle_colour():
    a = 0.14
    s = np.array([1 - a, 1 - a / 2, 1.0, 1 + a / 2, 1 + a, 1 + 2 * a])
    shade = muscle_shade(s, a).astype(int).sum(axis=1)
    assert (np.diff(shade[:5]) > 0).all() and shade[5] == shade[4]  # clipped beyond a
    assert (muscle_shade(np.array([1.0]), a)[0] == MATERIAL_RGB[MUSCLE]).all()


def test_expansion_is_one_before_settle_and_the_spec_sine_after():
    sim = ts.SimConfig(settle_time=0.1, amplitude=0.14)
    t = np.array([0.05, 0.2, 0.2 + 1 / 28])  # f = 7 Hz: a quarter cycle later
    s = expansion(t, np.array([0.0, 0.25]), 7.0, sim)  # [F, V]
    assert (s[0] == 1.0).all()
    np.testing.assert_allclose(s[1], [1 + 0.14 * math.sin(2 * math.pi * 1.4),
                                      1 + 0.14 * math.sin(2 * math.pi * 1.65)])
    np.testing.assert_allclose(s[2, 0] - 1, 0.14 * math.sin(2 * math.pi * 1.65), atol=1e-12)


def walker(direction: float, start=(0.3, -0.2), frames=20, voxel=0.01) -> Gait:
    """Two voxels side by side walking 10 voxels along ``direction`` (radians)."""
    d = np.array([math.cos(direction), math.sin(direction), 0.0])
    side = np.array([-d[1], d[0], 0.0]) * voxel
    com = np.array([*start, 0.005]) + np.linspace(0, 10 * voxel, frames)[:, None] * d
    centers = np.stack([com - side / 2, com + side / 2], axis=1)  # [F, 2, 3]
    return Gait(np.linspace(0, 1, frames), centers, np.zeros((frames, 2, 3), np.uint8), None)


@pytest.mark.parametrize("direction", [0.0, 0.7, math.pi / 2, -2.5, math.pi])
def test_a_lane_turns_the_gait_to_walk_along_x_and_keeps_its_shape(direction):
    gait, voxel = walker(direction), 0.01
    lane = lane_for(gait, 0.0, voxel)
    com = lane.place(gait.com)
    np.testing.assert_allclose(com[:, 1], com[0, 1], atol=1e-12)  # no sideways travel
    assert com[-1, 0] - com[0, 0] == pytest.approx(10 * voxel)
    c = lane.place(gait.centers)
    np.testing.assert_allclose(np.linalg.norm(c[:, 0] - c[:, 1], axis=1), voxel)
    assert c[..., 1].min() - 0.5 * voxel == pytest.approx(LANE_GAP * voxel)  # above the edge


def test_lanes_stack_without_overlap_whatever_the_directions():
    voxel, top, spans = 0.01, -LANE_GAP * 0.01, []
    for direction in (0.3, 2.0, -1.0, math.pi):
        gait = walker(direction, start=(0.0, 0.0))
        lane = lane_for(gait, top, voxel)
        y = lane.place(gait.centers)[..., 1]
        spans.append((y.min() - voxel / 2, y.max() + voxel / 2))
        top = lane.top
    for (_, hi), (lo, _) in zip(spans, spans[1:], strict=False):
        assert lo >= hi + LANE_GAP * voxel - 1e-12


def test_a_lane_turns_orientations_like_positions():
    gait = walker(1.1)
    lane = lane_for(gait, 0.0, 0.01)
    q = lane.turn(np.array([0.0, 0.0, 0.0, 1.0]))  # identity -> the lane's turn
    x, y, z, w = q
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z)]])
    v = np.array([1.0, 0.0, 0.0])
    turned = lane.place(lane.start + v) - lane.place(lane.start)
    np.testing.assert_allclose(rot @ v[:2], turned[:2], atol=1e-12)


def test_pareto_axes_are_round_and_hold_every_point():
    assert [chart.nice_ceil(x) for x in (0.7, 1.0, 6.85, 11, 151)] == [0.8, 1.0, 8.0, 15.0,
                                                                         200.0]
    rng = np.random.default_rng(1)
    age, fit = rng.integers(0, 140, 50).astype(float), rng.uniform(-0.5, 7.9, 50)
    ranges = pareto.axis_ranges(age, fit)
    assert ranges[0] >= age.max() and ranges[1] <= fit.min() and ranges[2] >= fit.max()
    xy = pareto.to_plot(age, fit, ranges)
    assert (xy >= 0).all() and (xy[:, 0] <= chart.WIDTH).all()
    assert (xy[:, 1] <= chart.HEIGHT).all()
    assert xy[np.argmax(fit), 1] == xy[:, 1].min()  # the fittest is drawn highest (y down)
    pos, text = pareto.axis_labels(ranges)
    assert len(pos) == len(text) and "age (generations)" in text


def tall_tilted_column(height=6, tilt=0.5, frames=12, voxel=0.01) -> Gait:
    """A 1 x 1 x ``height`` column walking 8 voxels along +x, its voxels turned by
    ``tilt`` radians about x (as the beam model's rigid voxels turn)."""
    z = (np.arange(height) + 0.5) * voxel
    x = np.linspace(0, 8 * voxel, frames)
    centers = np.stack(np.broadcast_arrays(x[:, None], 0.0, z[None]), axis=-1)  # [F, V, 3]
    half = 0.5 * tilt
    q = np.broadcast_to([math.sin(half), 0.0, 0.0, math.cos(half)], (frames, height, 4))
    return Gait(np.linspace(0, 1, frames), centers, np.zeros((frames, height, 3), np.uint8),
                q.copy())


def test_lanes_hold_every_turned_corner_and_clear_the_image_of_tall_bodies():
    """Boxes turned by the beam model reach past their centres' half voxel, and a tall
    body, seen VIEW_ELEVATION degrees up, covers the floor behind it: neighbouring lanes
    overlapped and final poses hung past their lane's floor."""
    from scipy.spatial.transform import Rotation

    from torchsoft.telemetry.voxels import VIEW_ELEVATION

    voxel, gait = 0.01, tall_tilted_column()
    first = lane_for(gait, -LANE_GAP * voxel, voxel)
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    turned = Rotation.from_quat(first.turn(gait.quaternions).reshape(-1, 4))  # x y z w
    offsets = np.stack([turned.apply(0.5 * voxel * s) for s in signs], axis=1)  # [F*V, 8, 3]
    corners = first.place(gait.centers).reshape(-1, 1, 3) + offsets - first.origin
    assert corners[..., 0].min() >= first.x_lo - 1e-12
    assert corners[..., 0].max() <= first.x_hi + 1e-12
    assert corners[..., 1].min() >= first.lo - 1e-12
    assert corners[..., 1].max() <= first.hi + 1e-12
    assert corners[..., 1].max() > gait.centers[..., 1].max() + 0.5 * voxel  # tilt shows
    second = lane_for(gait, first.top, voxel)
    height = corners[..., 2].max()
    image_edge = first.origin[1] + corners[..., 1].max() + height / math.tan(
        math.radians(VIEW_ELEVATION))
    assert second.origin[1] + second.lo >= image_edge + LANE_GAP * voxel - 1e-12


def test_lanes_go_in_columns_and_neither_lanes_nor_labels_meet():
    """Eleven gaits (a 1000-generation run's) fill columns of LANES_PER_COLUMN lanes side
    by side: each lane with its label is a rectangle that meets no other, and the extent
    that frames the camera holds them all (one tall stack left 60% of a wide panel empty
    and bunched the bodies)."""
    from torchsoft.telemetry.voxels import (
        LANES_PER_COLUMN,
        LaneColumns,
        gait_label,
        label_width,
        lane_grid,
    )

    voxel, char = 0.01, 0.9
    columns, boxes = LaneColumns(voxel), []
    for k, direction in enumerate((0.3, 2.0, -1.0, math.pi, 0.0, 1.2, -2.2, 0.5, 3.0, 1.0, 0)):
        gait, label = walker(direction, start=(0.1 * k, 0.0)), gait_label(100 * k, 3.14159)
        lane = columns.place(gait, label, char)
        x0 = lane.origin[0] + lane.x_lo
        boxes.append((x0 - (1 + label_width(label, char)) * voxel, lane.origin[1] + lane.lo,
                      lane.origin[0] + lane.x_hi, lane.origin[1] + lane.hi))
        c = lane.place(gait.centers)
        assert x0 <= c[..., 0].min() - 0.5 * voxel + 1e-12
    assert lane_grid(11) == (LANES_PER_COLUMN, 4)
    starts = sorted({round(b[0], 9) for b in boxes})
    assert len(starts) >= 4  # lanes of later columns start further right
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            apart = a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]
            assert apart, (a, b)
    x_lo, x_hi, y_hi = columns.extent
    assert all(x_lo <= b[0] + 1e-12 and b[2] <= x_hi + 1e-12 and b[3] <= y_hi + 1e-12
               for b in boxes)
    assert y_hi < 4 * (boxes[0][3] - boxes[0][1] + 2 * LANE_GAP * voxel)  # not one tall stack
