"""Progress: a tqdm bar on a terminal, plain log lines otherwise."""

from __future__ import annotations

import logging
import sys
import time

from tqdm import tqdm

log = logging.getLogger("torchsoft.evolution")


class Progress:
    """Report generation, best fitness, evaluations/s and ETA.

    Args:
        total: the last generation.
        start: the generation the run starts (or resumes) from.
        mode: 'auto' (a bar on a TTY, else lines), 'bar', 'lines' or 'off'.
        every_s: seconds between plain log lines.
    """

    MODES = ("auto", "bar", "lines", "off")

    def __init__(self, total: int, start: int = 0, mode: str = "auto", every_s: float = 10.0):
        if mode not in self.MODES:
            raise ValueError(f"log.progress: must be one of {list(self.MODES)}, got {mode!r}")
        if mode == "auto":
            mode = "bar" if sys.stdout.isatty() else "lines"
        self.mode, self.total, self.start, self.every_s = mode, total, start, every_s
        self._t0 = self._last = time.perf_counter()
        self._evals = 0
        self._bar = None
        if mode == "bar":
            self._bar = tqdm(total=total, initial=start, unit="gen", dynamic_ncols=True)

    def update(self, generation: int, best: float, evaluations: int) -> None:
        self._evals += evaluations
        now = time.perf_counter()
        rate = self._evals / max(now - self._t0, 1e-9)
        if self._bar is not None:
            self._bar.set_postfix(best=f"{best:.4g}", evals_s=f"{rate:.1f}", refresh=False)
            self._bar.update(generation - self._bar.n)
        elif self.mode == "lines" and (now - self._last >= self.every_s
                                       or generation in (self.start + 1, self.total)):
            self._last = now
            done = generation - self.start
            eta = (now - self._t0) / max(done, 1) * (self.total - generation)
            log.info("generation %d/%d  best %.4g  %.1f evals/s  ETA %.0fs",
                     generation, self.total, best, rate, eta)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
