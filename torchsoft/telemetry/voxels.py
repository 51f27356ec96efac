"""Voxel bodies for Rerun: the best morphology as solid boxes, and champions' gaits.

Bodies are one ``Boxes3D`` per voxel in the material palette of
:mod:`torchsoft.palette`. A gait re-simulates the robot with
``ts.simulate(record_every=k)`` and logs the moving voxel centres (muscles shaded by their
current expansion) and the centre-of-mass trail so far.

Each gait walks in its own **lane**: it is turned about the vertical so that its net
travel points along +x, and lanes are stacked along +y. A lane's floor outline holds
every corner of every box over the whole gait (turned boxes reach past their centres'
half-voxel margin), and the next lane starts a two-voxel gap beyond it plus what the
body's height covers behind it as the gait camera sees it, ``VIEW_ELEVATION`` degrees
up (height / tan(elevation)): so neither bodies nor their images overlap, whatever
their direction. A lane has a label (generation, fitness) to the left of its start,
clear of the body, and its trail is drawn just above the floor in a bright colour,
where the body does not hide it behind itself. Lanes go in columns of
``LANES_PER_COLUMN``: a run with many gaits fills a wide panel side by side instead of
one tall stack, which a wide view shrank to a strip (:class:`LaneColumns`).

A gait's rows carry two indexes, ``sim_time`` (its frames, to play it) and
``generation`` (all frames at the generation it was recorded), so on the ``generation``
timeline each gait appears at its generation in its final pose with its whole trail.
Only the fill mode is static (a style draws nothing alone), so nothing stands at the
origin before a gait exists. Every row
is sent as columns, one chunk per entity and gait, with no wall-clock ``log_time``.

Only ``trace.voxel_centers()``, ``trace.time``, ``trace.present`` and, for the beam model,
``trace.orientations`` ([F, B, X, Y, Z, 4] unit quaternions, w x y z) are read.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import rerun as rr
import torch

import torchsoft as ts
from torchsoft.palette import material_colors, muscle_shade
from torchsoft.physics.model import evaluation_steps
from torchsoft.physics.world import World, height
from torchsoft.telemetry.neural import output_shades
from torchsoft.types import MUSCLE

TRAIL_RGB = (255, 190, 0)
LANE_RGB = (170, 170, 170)
LANE_GAP = 2  # voxels between lanes
VIEW_ELEVATION = 60.0  # degrees above the floor of the gait camera (layout.lanes_eye)
LABEL_CHAR = 0.7  # voxels per character of a lane label at the gait camera's framing of ~3 lanes
LANES_PER_COLUMN = 3  # lanes stacked along +y before the next column starts along +x
GROUND_RGB = (150, 128, 100)
GROUND_AHEAD = 14  # voxels of ground drawn from a lane's start at least


def lane_grid(lanes: int) -> tuple[int, int]:
    """(rows, columns) of ``lanes`` lanes: columns of up to LANES_PER_COLUMN, filled in turn."""
    lanes = max(1, lanes)
    return min(lanes, LANES_PER_COLUMN), -(-lanes // LANES_PER_COLUMN)


def label_char(scale: float) -> float:
    """Voxels per character of a lane label when the gait camera stands ``scale`` times
    as far as it does for one column of LANES_PER_COLUMN lanes (layout.gait_framing): the
    text keeps its size on screen while the camera backs off, so it spans more floor."""
    return LABEL_CHAR * max(1.0, scale)


def gait_label(generation: int, fitness: float) -> str:
    """A lane's caption, short, so that a column's labels stay narrow (Rerun draws a
    3D label on one line)."""
    return f"gen {generation}: fitness {fitness:.2f}"


def label_width(label: str, char: float = LABEL_CHAR) -> float:
    """The floor a label spans along x, in voxels (its longest line)."""
    return char * max(len(line) for line in label.split("\n"))


def morphology_boxes(material: np.ndarray,
                     voxel_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres [V, 3], half sizes [V, 3] (metres) and colours [V, 3] of the filled voxels
    of a [X, Y, Z] material grid, resting on the floor at the origin. Boxes are a little
    smaller than their cells, so that single voxels stay visible in a block of one colour."""
    idx = np.argwhere(material > 0)  # [V, 3]
    centers = (idx + 0.5) * voxel_size  # [V, 3]
    return (centers, np.full_like(centers, 0.46 * voxel_size),
            material_colors(material[tuple(idx.T)]))


def record_every_for(robots: ts.Robots, sim: ts.SimConfig, frames: int) -> int:
    """Steps between recorded frames so the longest robot gives about ``frames`` frames."""
    steps = int(evaluation_steps(robots, sim).max())
    return max(1, math.ceil(steps / max(frames, 1)))


def simulate_gaits(robots: ts.Robots, sim: ts.SimConfig, frames: int) -> ts.SimResult:
    """Re-simulate B robots, recording about ``frames`` frames each (one batch)."""
    return ts.simulate(robots, sim, record_every=record_every_for(robots, sim, frames))


def expansion(time: np.ndarray, phase: np.ndarray, frequency: float, sim: ts.SimConfig):
    """[F, V] linear size factor s(t) = 1 + a sin(2 pi (f t + phase)) for t >= settle, else 1
    (Cheney et al. 2018's robot encoding), for [F] times and [V] phases."""
    s = 1.0 + sim.amplitude * np.sin(2 * np.pi * (frequency * time[:, None] + phase[None]))
    return np.where(time[:, None] >= sim.settle_time, s, 1.0)


@dataclasses.dataclass(frozen=True)
class Gait:
    """One robot's recorded frames, in world coordinates.

    Attributes:
        time: [F] seconds, strictly increasing.
        centers: [F, V, 3] metres, the present voxels.
        colors: [F, V, 3] uint8, muscles shaded by expansion.
        quaternions: [F, V, 4] (x, y, z, w) or None.
    """

    time: np.ndarray
    centers: np.ndarray
    colors: np.ndarray
    quaternions: np.ndarray | None

    @property
    def com(self) -> np.ndarray:
        """[F, 3] centre of mass (equal voxel masses)."""
        return self.centers.mean(axis=1)


def read_gait(res: ts.SimResult, b: int, robots: ts.Robots, sim: ts.SimConfig) -> Gait:
    """Robot ``b`` of a :func:`simulate_gaits` result, with its [X, Y, Z] materials and
    phases from ``robots``."""
    trace = res.trace
    time = trace.time[:, b].double().cpu().numpy()  # [F]
    keep = np.concatenate([[True], np.diff(time) > 0])  # frames after the robot's end repeat
    present = trace.present[b].cpu().numpy()  # [X, Y, Z]
    centers = trace.voxel_centers()[:, b].double().cpu().numpy()[keep][:, present]  # [F, V, 3]
    material = robots.material[b].cpu().numpy()[present]  # [V]
    colors = np.broadcast_to(material_colors(material), centers.shape).copy()  # [F, V, 3]
    muscle = material == MUSCLE
    if muscle.any() and trace.outputs is not None:  # controller 'neural': its networks
        out = trace.outputs[:, b].cpu().numpy()[keep][:, present][:, muscle]  # [F, M]
        colors[:, muscle] = output_shades(out, sim.amplitude)
    elif muscle.any():
        phase = robots.phase[b].double().cpu().numpy()[present][muscle]
        s = expansion(time[keep], phase, float(robots.frequency[b]), sim)  # [F, M]
        colors[:, muscle] = muscle_shade(s, sim.amplitude)
    quats = None
    if trace.orientations is not None:  # the beam model's rigid voxels turn
        q = trace.orientations[:, b].double().cpu().numpy()[keep][:, present]  # [F, V, 4] wxyz
        quats = q[..., [1, 2, 3, 0]]  # rerun's order: x, y, z, w
    return Gait(time[keep], centers, colors, quats)


@dataclasses.dataclass(frozen=True)
class Lane:
    """Where a gait is drawn: turned by ``angle`` about +z around its start, then moved so
    its start is at ``origin``; ``lo``/``hi`` bound its boxes along y and ``x_lo``/``x_hi``
    along x, in lane coordinates relative to the start, and ``behind`` (metres) is the
    floor its height covers beyond ``hi`` in the gait camera's view."""

    angle: float
    start: np.ndarray  # [3] world start centre of mass (z 0)
    origin: np.ndarray  # [3]
    lo: float
    hi: float
    x_lo: float
    x_hi: float
    behind: float = 0.0

    @property
    def top(self) -> float:
        """The lane's far edge along y, its body's image included: the next lane's floor."""
        return float(self.origin[1] + self.hi + self.behind)

    def place(self, p: np.ndarray) -> np.ndarray:
        """[..., 3] world positions -> positions in the lane."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        d = p - self.start
        return np.stack([c * d[..., 0] - s * d[..., 1], s * d[..., 0] + c * d[..., 1],
                         d[..., 2]], axis=-1) + self.origin

    def turn(self, q: np.ndarray) -> np.ndarray:
        """[..., 4] (x, y, z, w) orientations turned with the lane."""
        hz, hw = math.sin(0.5 * self.angle), math.cos(0.5 * self.angle)  # about +z
        x, y, z, w = np.moveaxis(q, -1, 0)
        return np.stack([hw * x - hz * y, hw * y + hz * x, hw * z + hz * w, hw * w - hz * z],
                        axis=-1)


def box_corners(centers: np.ndarray, quaternions: np.ndarray | None,
                half: float) -> np.ndarray:
    """[F, V, 8, 3] corners of boxes of half side ``half`` at [F, V, 3] centres, turned by
    [F, V, 4] (x, y, z, w) orientations (the beam model's), else axis-aligned."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                     dtype=np.float64)  # [8, 3]
    offsets = np.broadcast_to(half * signs, (*centers.shape[:2], 8, 3))  # [F, V, 8, 3]
    if quaternions is not None:
        q = quaternions[:, :, None]  # [F, V, 1, 4]
        u, w = q[..., :3], q[..., 3:]
        # v' = v + 2 w (u x v) + 2 u x (u x v), for a unit quaternion (u, w).
        t = 2 * np.cross(u, offsets)
        offsets = offsets + w * t + np.cross(u, t)
    return centers[:, :, None] + offsets


def lane_for(gait: Gait, below: float, voxel_size: float,
             start_x: float | None = None) -> Lane:
    """The lane of a gait above the lane edge ``below`` (metres along y): bounded by its
    boxes' corners, as drawn, over the whole gait (see the module docstring). With
    ``start_x`` its boxes start there along x; otherwise its start sits at x = 0."""
    com = gait.com
    travel = com[-1, :2] - com[0, :2]
    angle = -math.atan2(travel[1], travel[0]) if np.hypot(*travel) > 1e-9 else 0.0
    start = np.array([com[0, 0], com[0, 1], 0.0])
    probe = Lane(angle, start, np.zeros(3), 0.0, 0.0, 0.0, 0.0)
    turned = None if gait.quaternions is None else probe.turn(gait.quaternions)
    corners = box_corners(probe.place(gait.centers), turned, 0.5 * voxel_size)  # [F, V, 8, 3]
    lo, hi = corners[..., 1].min(), corners[..., 1].max()
    x_lo, x_hi = corners[..., 0].min(), corners[..., 0].max()
    behind = max(float(corners[..., 2].max()), 0.0) / math.tan(math.radians(VIEW_ELEVATION))
    x = 0.0 if start_x is None else start_x - float(x_lo)
    origin = np.array([x, below + LANE_GAP * voxel_size - lo, 0.0])
    return Lane(angle, start, origin, float(lo), float(hi), float(x_lo), float(x_hi),
                behind)


class LaneColumns:
    """Where a trial's next lane goes: up the current column (along +y) until it holds
    LANES_PER_COLUMN lanes, then at the foot of a new column to the right of everything
    drawn so far (the previous column's lanes and the new lane's label), so that no lane
    or label meets another."""

    def __init__(self, voxel_size: float, world: World | None = None) -> None:
        self.voxel = voxel_size
        # voxels drawn from each lane's start at least: its ground (ground_mesh), if any
        self.reach = 0 if world is None or world.flat else GROUND_AHEAD
        self.count = 0
        self.below = -LANE_GAP * voxel_size  # the lane edge the next lane rests on (y)
        self.start_x: float | None = None  # the current column's lane start (x); None: 0
        self.right = -math.inf  # the right edge of every lane so far (x)
        self.extent = [math.inf, -math.inf, -math.inf]  # x low (labels), x high, y high

    def place(self, gait: Gait, label: str = "", char: float = LABEL_CHAR) -> Lane:
        """The lane of ``gait`` (captioned ``label``), and the next lane's place."""
        v = self.voxel
        room = (1 + label_width(label, char)) * v if label else 0.0
        if self.count and self.count % LANES_PER_COLUMN == 0:  # a new column
            self.below = -LANE_GAP * v
            self.start_x = self.right + LANE_GAP * v + room
        lane = lane_for(gait, self.below, v, self.start_x)
        self.count += 1
        self.below = lane.top
        x0 = lane.origin[0] + lane.x_lo
        self.right = max(self.right, lane.origin[0] + lane.x_hi, x0 + (self.reach - 1) * v)
        self.extent = [min(self.extent[0], x0 - room), self.right,
                       max(self.extent[2], lane.top)]
        return lane


def ground_mesh(world: World, lane: Lane, voxel_size: float,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ground under a lane as a height-field mesh in lane coordinates: vertices
    [N, 3], triangles [M, 3] and normals [N, 3], sampled every quarter voxel over the
    lane's floor outline (with a voxel's margin) and GROUND_AHEAD voxels past its
    start, so that a robot that hardly moved still shows what lay ahead of it, and
    risers read as walls."""
    L = voxel_size
    x0 = lane.origin[0] + lane.x_lo - L
    x1 = max(lane.origin[0] + lane.x_hi + L, x0 + GROUND_AHEAD * L)
    y0, y1 = lane.origin[1] + lane.lo - L, lane.origin[1] + lane.hi + L
    nx, ny = int(np.ceil((x1 - x0) / (0.25 * L))) + 1, int(np.ceil((y1 - y0) / (0.25 * L))) + 1
    gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
    c, s = math.cos(lane.angle), math.sin(lane.angle)  # lane -> world: the turn undone
    dx, dy = gx - lane.origin[0], gy - lane.origin[1]
    wx, wy = c * dx + s * dy + lane.start[0], -s * dx + c * dy + lane.start[1]
    z = height(world, torch.from_numpy(wx), torch.from_numpy(wy), L).numpy()
    vertices = np.stack([gx, gy, z], axis=-1).reshape(-1, 3)
    i = np.arange(nx * ny).reshape(nx, ny)
    a, b, d, e = i[:-1, :-1], i[1:, :-1], i[:-1, 1:], i[1:, 1:]
    triangles = np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3),
                                np.stack([a, e, d], -1).reshape(-1, 3)])
    zx, zy = np.gradient(z, gx[:, 0], gy[0], edge_order=1)
    normals = np.stack([-zx, -zy, np.ones_like(z)], axis=-1).reshape(-1, 3)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return vertices, triangles, normals


def send_gait(stream: rr.RecordingStream, entity: str, gait: Gait, lane: Lane,
              voxel_size: float, *, generation: int | None = None, label: str = "",
              label_rgb: tuple[int, int, int] | None = None,
              char: float = LABEL_CHAR, world: World | None = None) -> None:
    """Log a gait under ``entity``/body, /com, /lane and /label.

    Args:
        stream: the recording.
        entity: e.g. ``gait/gen-000100``.
        gait: from :func:`read_gait`.
        lane: from :func:`lane_for`.
        voxel_size: metres.
        generation: also index every row by this generation (see the module docstring).
        label: the lane's caption, and label_rgb its colour (None: the viewer's).
        char: voxels per character of the caption at the camera's framing (label_char).
        world: the ground the gait walked on; other than flat, it is drawn under the lane
            (``entity``/ground) and the trail follows it.
    """
    f, v = gait.centers.shape[:2]
    times = [rr.TimeColumn("sim_time", duration=gait.time)]
    first = [rr.TimeColumn("sim_time", duration=gait.time[:1])]
    if generation is not None:
        times.append(rr.TimeColumn("generation", sequence=np.full(f, generation)))
        first.append(rr.TimeColumn("generation", sequence=[generation]))
    centers = lane.place(gait.centers)  # [F, V, 3]
    # A style alone draws nothing, so this static row adds nothing before the gait exists.
    stream.log(f"{entity}/body", rr.Boxes3D.from_fields(fill_mode="solid"), static=True)
    stream.send_columns(f"{entity}/body", indexes=first, columns=rr.Boxes3D.columns(
        half_sizes=np.full((v, 3), 0.5 * voxel_size)).partition([v]))
    body = {"centers": centers.reshape(-1, 3), "colors": gait.colors.reshape(-1, 3)}
    if gait.quaternions is not None:
        body["quaternions"] = lane.turn(gait.quaternions).reshape(-1, 4)
    stream.send_columns(f"{entity}/body", indexes=times,
                        columns=rr.Boxes3D.columns(**body).partition([v] * f))
    com = lane.place(gait.com)  # [F, 3]
    com[:, 2] = 0.15 * voxel_size  # just above the floor
    if world is not None and not world.flat:
        vertices, triangles, normals = ground_mesh(world, lane, voxel_size)
        for part, n in (({"vertex_positions": vertices, "vertex_normals": normals},
                         len(vertices)), ({"triangle_indices": triangles}, len(triangles)),
                        ({"albedo_factor": [GROUND_RGB]}, 1)):  # one row each, lengths apart
            stream.send_columns(f"{entity}/ground", indexes=first,
                                columns=rr.Mesh3D.columns(**part).partition([n]))
        com[:, 2] += height(world, torch.from_numpy(gait.com[:, 0]),
                            torch.from_numpy(gait.com[:, 1]), voxel_size).numpy()
    stream.send_columns(f"{entity}/com", indexes=first, columns=rr.LineStrips3D.columns(
        colors=[TRAIL_RGB], radii=[0.12 * voxel_size]))
    stream.send_columns(f"{entity}/com", indexes=times,
                        columns=rr.LineStrips3D.columns(strips=[com[: i + 1] for i in range(f)]))
    x0, x1 = lane.origin[0] + lane.x_lo, lane.origin[0] + lane.x_hi
    y0, y1 = lane.origin[1] + lane.lo, lane.origin[1] + lane.hi
    outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]])
    stream.send_columns(f"{entity}/lane", indexes=first, columns=rr.LineStrips3D.columns(
        strips=[outline], colors=[LANE_RGB], radii=[0.04 * voxel_size]))
    if label:
        stream.send_columns(f"{entity}/label", indexes=first, columns=rr.Points3D.columns(
            positions=[label_anchor(label, x0, 0.5 * (y0 + y1), voxel_size, char)],
            labels=[label],
            radii=[0.0], show_labels=[True],
            **({} if label_rgb is None else {"colors": [label_rgb]})))


def label_anchor(label: str, x0: float, y: float, voxel_size: float,
                 char: float = LABEL_CHAR) -> list[float]:
    """Where a lane's label goes: centred on its text, so its right end stays a voxel left
    of the lane's start (``x0``), where no body of the lane ever stands."""
    width = label_width(label, char)  # voxels
    return [x0 - (1 + 0.5 * width) * voxel_size, y, 0.0]
