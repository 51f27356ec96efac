"""Rerun recordings: one headless ``trial-<seed>.rrd`` per trial (SPEC section 6).

Each recording holds a blueprint and the best and median fitness of the surviving
population on a ``generation`` timeline. Values are buffered and sent as columns (one
chunk per flush, not one per generation), which keeps a 5000-generation file small.
Viewing is opt-in: ``rerun trial-1.rrd``.
"""

from __future__ import annotations

import os
import time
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
        flush_every: generations buffered before they are sent.
        flush_s: seconds after which a non-empty buffer is sent anyway.
    """

    def __init__(self, run_dir: str | os.PathLike, seeds: list[int] | tuple[int, ...],
                 flush_every: int = 100, flush_s: float = 10.0) -> None:
        self.flush_every, self.flush_s = flush_every, flush_s
        self.streams: list[rr.RecordingStream] = []
        for seed in seeds:
            stream = rr.RecordingStream("torchsoft", recording_id=f"trial-{seed}")
            stream.save(Path(run_dir) / f"trial-{seed}.rrd", default_blueprint=blueprint())
            stream.log("fitness/best", rr.SeriesLines(names="best", colors=[230, 90, 40]),
                       static=True)
            stream.log("fitness/median", rr.SeriesLines(names="median", colors=[60, 120, 220]),
                       static=True)
            self.streams.append(stream)
        self._generations: list[int] = []
        self._best: list[np.ndarray] = []
        self._median: list[np.ndarray] = []
        self._last = time.monotonic()

    def log_fitness(self, generation: int, best: np.ndarray, median: np.ndarray) -> None:
        """Log one generation.

        Args:
            generation: g.
            best: [T] best fitness of each trial's survivors (NaN: none valid).
            median: [T] median fitness of each trial's survivors.
        """
        self._generations.append(generation)
        self._best.append(np.asarray(best, dtype=np.float64))
        self._median.append(np.asarray(median, dtype=np.float64))
        if (len(self._generations) >= self.flush_every
                or time.monotonic() - self._last >= self.flush_s):
            self.flush()

    def flush(self) -> None:
        """Send the buffered generations, one column chunk per series and trial."""
        self._last = time.monotonic()
        if not self._generations:
            return
        gens = np.asarray(self._generations, dtype=np.int64)
        for name, values in (("best", np.stack(self._best)), ("median", np.stack(self._median))):
            for t, stream in enumerate(self.streams):
                v = values[:, t]  # [G]
                ok = np.isfinite(v)
                if ok.any():
                    stream.send_columns(
                        f"fitness/{name}",
                        indexes=[rr.TimeColumn("generation", sequence=gens[ok])],
                        columns=rr.Scalars.columns(scalars=v[ok]),
                    )
        self._generations, self._best, self._median = [], [], []

    def close(self) -> None:
        self.flush()
        for stream in self.streams:
            stream.flush()
            stream.disconnect()
        self.streams = []
