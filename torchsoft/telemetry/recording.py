"""Rerun recordings: one headless ``trial-<seed>.rrd`` per trial (SPEC section 6).

Each recording holds a blueprint and the best and median fitness of the surviving
population on a ``generation`` timeline. Viewing is opt-in:
``rerun trial-1.rrd``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb


def blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(rrb.TimeSeriesView(origin="/fitness", name="fitness"),
                         collapse_panels=True)


class FitnessRecordings:
    """One Rerun recording per trial, saved to ``run_dir/trial-<seed>.rrd``.

    Args:
        run_dir: where the ``.rrd`` files go.
        seeds: the trial seeds.
    """

    def __init__(self, run_dir: str | os.PathLike, seeds: list[int] | tuple[int, ...]) -> None:
        self.streams: list[rr.RecordingStream] = []
        for seed in seeds:
            stream = rr.RecordingStream("torchsoft", recording_id=f"trial-{seed}")
            stream.save(Path(run_dir) / f"trial-{seed}.rrd", default_blueprint=blueprint())
            stream.log("fitness/best", rr.SeriesLines(names="best", colors=[230, 90, 40]),
                       static=True)
            stream.log("fitness/median", rr.SeriesLines(names="median", colors=[60, 120, 220]),
                       static=True)
            self.streams.append(stream)

    def log_fitness(self, generation: int, best: np.ndarray, median: np.ndarray) -> None:
        """Log one generation.

        Args:
            generation: g.
            best: [T] best fitness of each trial's survivors.
            median: [T] median fitness of each trial's survivors.
        """
        for stream, b, m in zip(self.streams, best, median, strict=True):
            stream.set_time("generation", sequence=generation)
            if np.isfinite(b):
                stream.log("fitness/best", rr.Scalars(float(b)))
            if np.isfinite(m):
                stream.log("fitness/median", rr.Scalars(float(m)))

    def close(self) -> None:
        for stream in self.streams:
            stream.flush()
            stream.disconnect()
        self.streams = []
