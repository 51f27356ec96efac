"""Torch's intra-op thread count, narrowed for work made of many tiny tensor ops.

Genome edits and CPPN rendering run thousands of small ops. Splitting each across
threads costs more than it saves, and on a loaded machine (other processes on the same
cores) the threads' barriers made mutation 10-40x slower than one thread (measured on
the 2-core CI machine). The physics, which has real work per op, keeps every thread.
Between parallel regions the idle workers sleep instead of spinning: ``torchsoft.openmp``
sets ``OMP_WAIT_POLICY=PASSIVE`` when torchsoft is imported before torch.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections.abc import Callable, Iterator
from typing import TypeVar

import torch

F = TypeVar("F", bound=Callable)


def allowed_cpus() -> int:
    """The CPUs this process is given: ``SLURM_CPUS_PER_TASK`` inside a SLURM job that
    asked for CPUs (without CPU binding, task/none, a job's affinity is the whole node, so
    threads that followed it would crowd the other jobs there), else its CPU affinity."""
    slurm = os.environ.get("SLURM_CPUS_PER_TASK", "")
    if slurm.isdigit() and int(slurm) > 0:
        return int(slurm)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run the body with one torch thread, then restore the previous count."""
    previous = torch.get_num_threads()
    if previous == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def single_threaded(fn: F) -> F:
    """Decorator form of :func:`one_thread`."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with one_thread():
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
