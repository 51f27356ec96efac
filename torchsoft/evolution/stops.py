"""Why a run stops early: a Ctrl-C, a signal, or generations in which no new robot can be scored.

* :class:`Interrupted` is the ``KeyboardInterrupt`` of a run, carrying the generation it
  reached and its last checkpoint, so that a front end can say in one line how to resume.
* :class:`StopSignals` catches SIGTERM (``scancel``, a preemption), SIGUSR1 and SIGUSR2
  (SLURM's warning before a time limit; submitit requeues on SIGUSR2) during a run. A
  signal during a generation abandons it at once (the physics kernel returns first); one
  between generations stops the run before the next. Either way the run checkpoints its
  last whole generation and raises :class:`Stopped`, well inside SLURM's 30 s KillWait.
* :class:`DeadGenerations` watches every generation's new robots. When every one of a
  trial's new robots diverged or is not viable, the trial learns nothing (its best is
  -inf, shown as nan): that is logged as a warning, and after ``patience`` such
  generations in a row the run stops with :class:`RunFailed`. Unstable physics settings
  (a fixed ``sim.dt`` above the stability limit, say) do this from generation 0.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator

import numpy as np
import torch

from torchsoft.evolution.step import GenerationRecord

log = logging.getLogger(__name__)
PATIENCE = 5  # dead generations in a row before the run is stopped


class Interrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C (SIGINT).

    Attributes:
        generation: the last completed generation (-1: the initial population was not
            finished).
        checkpoint: the generation of the last checkpoint, or -1 when there is none.
    """

    def __init__(self, generation: int, checkpoint: int) -> None:
        super().__init__(f"interrupted after generation {generation}, last checkpoint at "
                         f"generation {checkpoint}")
        self.generation = generation
        self.checkpoint = checkpoint


class Stopped(Interrupted):
    """A run stopped by a signal, after checkpointing its last whole generation.

    Attributes:
        signal: the signal's number (``signal.SIGTERM``, ...).
    """

    def __init__(self, signum: int, generation: int, checkpoint: int) -> None:
        super().__init__(generation, checkpoint)
        self.signal = signum
        self.args = (f"stopped by {signal.Signals(signum).name} after generation "
                     f"{generation}, checkpoint at generation {checkpoint}",)


class GenerationAbandoned(BaseException):
    """Raised by the signal handler inside :meth:`StopSignals.abortable`: the work there
    is to be thrown away (a BaseException, so that no ``except Exception`` keeps it)."""


STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2)


class StopSignals:
    """``with StopSignals() as stop:`` catches :data:`STOP_SIGNALS` for the body and puts
    the previous handlers back after it (only in the main thread; elsewhere it does
    nothing, as Python delivers signals to the main thread alone).

    Attributes:
        received: the first signal caught, or None.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._abortable = False
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                self._previous[signum] = signal.signal(signum, self._catch)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _catch(self, signum: int, frame) -> None:
        if self.received is None:
            self.received = signum
            log.warning("caught %s: stopping at the last whole generation",
                        signal.Signals(signum).name)
        if self._abortable:
            self._abortable = False
            raise GenerationAbandoned

    @contextlib.contextmanager
    def abortable(self) -> Iterator[None]:
        """Run the body (work that may be thrown away, e.g. a generation's step) so that a
        signal abandons it at once; raises :class:`GenerationAbandoned` then, or on entry
        when a signal came before."""
        if self.received is not None:
            raise GenerationAbandoned
        self._abortable = True
        try:
            yield
        finally:
            self._abortable = False


class RunFailed(RuntimeError):
    """A run that cannot make progress (every new robot of a trial invalid for too long)."""


class DeadGenerations:
    """Counts, per trial, consecutive generations whose new robots are all invalid.

    Args:
        names: [T] the trials' names for messages (``trial-<seed>``, or
            ``<treatment>-trial-<seed>`` in a run of several treatments)
        population: P, new robots per trial and generation (the last P of a record).
        patience: dead generations in a row that stop the run.
    """

    def __init__(self, names, population: int, patience: int = PATIENCE) -> None:
        self.names = tuple(names)
        self.population = population
        self.patience = patience
        self.streak = np.zeros(len(self.names), dtype=np.int64)  # [T]

    def check(self, record: GenerationRecord) -> None:
        """Warn about each dead trial of this generation; raise once one stays dead.

        Raises:
            RunFailed: a trial has had ``patience`` dead generations in a row.
        """
        new = slice(-self.population, None)  # the initial robots, or the children
        fitness = record.fitness[:, new]  # [T, P], -inf where invalid
        diverged = record.diverged[:, new].sum(1)  # [T]
        dead = ~torch.isfinite(fitness).any(1)  # [T]
        self.streak = np.where(dead.numpy(), self.streak + 1, 0)
        for t in np.flatnonzero(dead.numpy()):
            d = int(diverged[t])
            log.warning(
                "generation %d, %s: none of the %d new robots could be scored (%d "
                "diverged, %d not viable); the run stops after %d such generations in a row "
                "(now %d)", record.generation, self.names[t], self.population, d,
                self.population - d, self.patience, self.streak[t])
        worst = int(np.argmax(self.streak))
        if self.streak[worst] >= self.patience:
            d = int(diverged[worst])
            cause = ("they diverged: the physics is unstable; check sim.dt, sim.dt_fraction "
                     "and the material settings" if d == self.population else
                     "they diverged or were not viable; check the sim.* and genome.* settings")
            raise RunFailed(
                f"{self.names[worst]}: no new robot could be scored for "
                f"{self.patience} generations in a row (up to generation "
                f"{record.generation}); {cause}")
