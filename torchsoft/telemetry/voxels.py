"""Voxel bodies for Rerun: the best morphology as solid boxes, and a champion's gait.

A body is one ``Boxes3D`` per voxel, coloured by material (the VoxCad palette of the
paper's figures: passive blue, muscle red, hard grey). A gait re-simulates the robot with
``ts.simulate(record_every=k)`` and logs, on the ``sim_time`` timeline, the moving voxel
centres (and, for the beam model, each voxel's orientation) and the trail of the centre
of mass so far. Everything is sent as columns, so a
gait is one chunk per entity and carries no wall-clock ``log_time``.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

import torchsoft as ts
from torchsoft.physics.model import evaluation_steps
from torchsoft.types import HARD, MUSCLE, PASSIVE

MATERIAL_COLORS = {PASSIVE: (60, 130, 230), MUSCLE: (225, 60, 50), HARD: (130, 130, 130)}


def material_colors(material: np.ndarray) -> np.ndarray:
    """[V, 3] uint8 colours for [V] material codes."""
    lut = np.zeros((max(MATERIAL_COLORS) + 1, 3), dtype=np.uint8)
    for code, rgb in MATERIAL_COLORS.items():
        lut[code] = rgb
    return lut[material]


def morphology_boxes(material: np.ndarray,
                     voxel_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres [V, 3], half sizes [V, 3] (metres) and colours [V, 3] of the filled voxels
    of a [X, Y, Z] material grid, resting on the floor at the origin."""
    idx = np.argwhere(material > 0)  # [V, 3]
    centers = (idx + 0.5) * voxel_size  # [V, 3]
    return (centers, np.full_like(centers, 0.5 * voxel_size),
            material_colors(material[tuple(idx.T)]))


def record_every_for(robots: ts.Robots, sim: ts.SimConfig, frames: int) -> int:
    """Steps between recorded frames so the longest robot gives about ``frames`` frames."""
    steps = int(evaluation_steps(robots, sim).max())
    return max(1, math.ceil(steps / max(frames, 1)))


def simulate_gaits(robots: ts.Robots, sim: ts.SimConfig, frames: int) -> ts.SimResult:
    """Re-simulate B robots, recording about ``frames`` frames each (one batch)."""
    return ts.simulate(robots, sim, record_every=record_every_for(robots, sim, frames))


def send_gait(stream: rr.RecordingStream, entity: str, res: ts.SimResult, b: int,
              material: np.ndarray, voxel_size: float,
              offset: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
    """Log robot ``b`` of a traced result under ``entity``/body and ``entity``/com.

    Args:
        stream: the recording.
        entity: e.g. ``gait/gen-000100``.
        res: a :func:`simulate_gaits` result.
        b: the robot in the batch.
        material: [X, Y, Z] its material codes.
        voxel_size: metres.
        offset: metres added to every position (gaits of different generations side by side).
    """
    trace = res.trace
    time = trace.time[:, b].double().cpu().numpy()  # [F]
    keep = np.concatenate([[True], np.diff(time) > 0])  # frames after the robot's end repeat
    time = time[keep]
    centers = trace.voxel_centers()[:, b].double().cpu().numpy()[keep]  # [F, X, Y, Z, 3]
    present = trace.present[b].cpu().numpy()
    voxels = centers[:, present] + np.asarray(offset)  # [F, V, 3]
    f, v = voxels.shape[:2]
    # Sizes, colours and fill mode do not change: static, so only the centres move.
    stream.log(f"{entity}/body", rr.Boxes3D.from_fields(
        half_sizes=np.full((v, 3), 0.5 * voxel_size), colors=material_colors(material[present]),
        fill_mode="solid"), static=True)
    times = rr.TimeColumn("sim_time", duration=time)
    columns = {"centers": voxels.reshape(-1, 3)}
    if trace.orientations is not None:  # the beam model's rigid voxels turn
        q = trace.orientations[:, b].double().cpu().numpy()[keep][:, present]  # [F, V, 4] wxyz
        columns["quaternions"] = q[..., [1, 2, 3, 0]].reshape(-1, 4)  # rerun wants xyzw
    stream.send_columns(f"{entity}/body", indexes=[times],
                        columns=rr.Boxes3D.columns(**columns).partition([v] * f))
    com = voxels.mean(axis=1)  # [F, 3] (equal voxel masses)
    com[:, 2] = offset[2]  # the trail is drawn on the floor
    stream.log(f"{entity}/com", rr.LineStrips3D.from_fields(
        colors=[250, 200, 40], radii=0.1 * voxel_size), static=True)
    stream.send_columns(f"{entity}/com", indexes=[times],
                        columns=rr.LineStrips3D.columns(strips=[com[: i + 1] for i in range(f)]))
