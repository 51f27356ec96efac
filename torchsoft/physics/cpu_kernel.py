"""What the fused CPU kernels share: building them, and running them tile by tile.

Each kernel (lattice/native_step.cpp, beam/native_step.cpp) is compiled on first use (a
few seconds) with the system C++ compiler into a per-machine cache (``$TORCHSOFT_CACHE``
or ``~/.cache/torchsoft``) keyed by the source and its local headers (robot_clock.h), the
flags and the CPU. The kernels need no PyTorch headers. ctypes releases the GIL during
a call, so tiles of robots run in parallel on ``torch.get_num_threads()`` Python threads.
"""

from __future__ import annotations

import bisect
import ctypes
import functools
import hashlib
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

import torch

# -fopenmp-simd honours the kernels' `omp simd` loops without an OpenMP runtime;
# -ffp-contract=off keeps SIMD lanes and scalar tails bit-identical (no FMA contraction).
# -fno-trapping-math changes no value (traps are off anyway): without it GCC will not
# if-convert a float select (x > tiny ? x : tiny) or vectorise floor on CPUs without
# AVX-512's masks, and left the beam kernel's frame loop, voxel updates and volumetric
# terms scalar on an AVX2 machine (AMD EPYC): 2x slower at R=5, B=750.
FLAGS = ["-O3", "-march=native", "-mprefer-vector-width=512", "-fopenmp-simd",
         "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math", "-fPIC", "-shared",
         "-std=c++17"]
# Every kernel entry point: (dims, pointers, scalars, k0, nsteps, b0, nb).
STEP_ARGS = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64,
             ctypes.c_int64, ctypes.c_int64, ctypes.c_int64]


def _cache_dir() -> Path:
    root = os.environ.get("TORCHSOFT_CACHE") or Path.home() / ".cache" / "torchsoft"
    return Path(root)


def _cpu_id() -> str:
    try:
        flags = [ln for ln in Path("/proc/cpuinfo").read_text().splitlines()
                 if ln.startswith(("flags", "model name"))][:2]
    except OSError:
        flags = []
    return platform.machine() + "|".join(flags)


_LOCAL_INCLUDE = re.compile(rb'^\s*#include\s+"([^"]+)"', re.MULTILINE)


def local_sources(source: Path) -> list[Path]:
    """``source`` and the local headers it includes (``#include "..."``, recursively, in
    order of first inclusion, each once): the files a kernel's build and digest read,
    which a wheel must ship."""
    headers = [source.parent / name.decode()
               for name in _LOCAL_INCLUDE.findall(source.read_bytes())]
    found = [source, *(p for h in headers for p in local_sources(h))]
    return list(dict.fromkeys(p.resolve() for p in found))


def _source_bytes(source: Path) -> bytes:
    """The source with its local headers, so that editing a header rebuilds every kernel
    that uses it."""
    return b"".join(p.read_bytes() for p in local_sources(source))


def source_digest(source: Path) -> str:
    """12 hex digits of ``source`` with its local headers. Two torchsoft versions whose
    kernel has the same digest compute the same numbers on any CPU (the flags allow no FMA
    contraction and no fast-math; the only libm calls are each robot's actuation sin and
    cos in float64, robot_clock.h, rounded to the state's dtype, so they agree wherever
    the C library's sin and cos do); a different digest may round differently."""
    return hashlib.sha256(_source_bytes(source)).hexdigest()[:12]


@functools.lru_cache(maxsize=8)
def build(source: Path, defines: tuple[str, ...] = ()) -> ctypes.CDLL | None:
    """The compiled ``source`` (with ``-D`` for each of ``defines``), or None when no C++
    compiler is there or the build fails."""
    compiler = shutil.which(os.environ.get("CXX", "g++")) or shutil.which("c++")
    if compiler is None:
        return None
    flags = [*FLAGS, *(f"-D{d}" for d in defines)]
    key = hashlib.sha256(
        _source_bytes(source) + " ".join(flags).encode() + compiler.encode()
        + _cpu_id().encode()
    ).hexdigest()[:16]
    target = _cache_dir() / f"{source.parent.name}-{source.stem}-{key}.so"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError:  # e.g. a read-only home: build into the temp folder instead
        target = Path(tempfile.gettempdir()) / "torchsoft-native-cache" / target.name
        target.parent.mkdir(parents=True, exist_ok=True)
    if not target.exists():  # the first use on this machine: say why it pauses
        print(f"torchsoft: compiling the C++ kernel {source.parent.name}/{source.name} "
              f"(first use, about 10 s) into {target.parent}", file=sys.stderr, flush=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".so")
        os.close(fd)
        try:
            subprocess.run([compiler, *flags, str(source), "-o", tmp], check=True,
                           capture_output=True, text=True)
            os.replace(tmp, target)  # atomic: concurrent builders race harmlessly
        except (subprocess.CalledProcessError, OSError):
            if os.path.exists(tmp):
                os.unlink(tmp)
            return None
    return ctypes.CDLL(str(target))


def load_steps(source: Path, prefix: str, defines: tuple[str, ...] = ()
               ) -> ctypes.CDLL | None:
    """``build(source, defines)`` with its step entry points ``{prefix}_f32`` and
    ``{prefix}_f64`` bound to STEP_ARGS, or None when it does not build."""
    lib = build(source, defines)
    if lib is None:
        return None
    for dtype in ("f32", "f64"):
        fn = getattr(lib, f"{prefix}_{dtype}")
        fn.argtypes = STEP_ARGS
        fn.restype = None
    return lib


class Tiles:
    """Balanced tiles of at most ``tile`` robots over ``torch.get_num_threads()`` threads.

    Callers sort robots by duration, so the finished robots are a prefix. While more than
    ``tile`` per thread run, the tiles are the fixed ones (at most ``tile`` robots, a
    multiple of the thread count of them), the first trimmed to its running robots, and
    the pool's threads take them in turn. Below that, the running robots are split into one
    tile per thread, so that small batches keep every thread busy to the end, and split by
    cost: robots differ in how much self-collision upkeep a step takes (a fast mover
    rebuilds its near list more often), so each robot's cost is estimated from the time
    its tile took on the calls before (the tile's seconds a robot-step, smoothed) and the
    cut falls where the threads' estimates are equal. (On 25 robots at R = 10, split 13
    and 12 by count, the first tile took 1.4x as long as the second each call.) A robot's
    arithmetic does not depend on its tile, so re-tiling changes no result.
    """

    SMOOTHING = 0.5  # weight of the latest call in a robot's cost estimate
    SEGMENT = 256  # steps between the re-cuts of a small batch

    def __init__(self, end_steps: list[int], tile: int = 32):
        self.threads = max(1, torch.get_num_threads())
        self.tile = tile
        self.ends = end_steps
        self._sorted = all(a <= b for a, b in zip(end_steps, end_steps[1:], strict=False))
        B = len(end_steps)
        count = self.threads * -(-B // (tile * self.threads)) if B else 1
        size = max(1, -(-B // count))
        self._fixed = [(b0, min(size, B - b0)) for b0 in range(0, B, size)]
        self._tilings: dict[int, list[tuple[int, int, int]]] = {}
        self.cost: list[float | None] = [None] * B  # seconds a robot-step, once measured

    def at(self, k0: int) -> list[tuple[int, int, int]]:
        """Tiles (b0, nb, last step) of the robots still running at step k0."""
        first = bisect.bisect_right(self.ends, k0) if self._sorted else 0
        B = len(self.ends)
        live = B - first
        if live > self.tile * self.threads:
            if first not in self._tilings:
                spans = [(max(b0, first), b0 + nb) for b0, nb in self._fixed if b0 + nb > first]
                self._tilings[first] = [(b0, b1 - b0, max(self.ends[b0:b1])) for b0, b1 in spans]
            return self._tilings[first]
        spans = balanced(self.cost[first:], self.threads, first)
        return [(b0, b1 - b0, max(self.ends[b0:b1])) for b0, b1 in spans]

    def run(self, call: Callable[[int, int, int, int], None], k0: int, n: int) -> None:
        """``call(b0, nb, k, steps)`` for every tile with steps left in [k0, k0 + n), on the
        thread pool: while there are more tiles than threads, each tile in one call, the
        longest first (the threads take them in turn, so the last to start are the
        shortest and the threads finish together); otherwise in segments of SEGMENT steps,
        the robots re-cut by their measured cost before each."""
        k, end = k0, k0 + n
        while k < end:
            tiles = self.at(k)
            timed = len(tiles) <= self.threads  # one tile a thread: the split is by cost
            stop = min(end, k + self.SEGMENT) if timed else end
            tiles = sorted(tiles, key=lambda t, k=k, stop=stop: -(min(stop, t[2]) - k) * t[1])
            parallel(functools.partial(self._one, call, k, stop, timed), tiles, self.threads)
            k = stop

    def _one(self, call: Callable[[int, int, int, int], None], k: int, stop: int,
             timed: bool, b0: int, nb: int, last: int) -> None:
        """One tile's call from step k to ``stop`` (or its last robot's end), timed into
        its robots' cost estimates when ``timed``."""
        steps = min(stop, last) - k
        if steps <= 0:
            return
        start = time.perf_counter()
        call(b0, nb, k, steps)
        if timed:
            per = (time.perf_counter() - start) / (steps * nb)
            w = self.SMOOTHING
            for b in range(b0, b0 + nb):
                old = self.cost[b]
                self.cost[b] = per if old is None else w * per + (1 - w) * old


def balanced(cost: list[float | None], parts: int, offset: int = 0) -> list[tuple[int, int]]:
    """At most ``parts`` contiguous [lo, hi) spans (shifted by ``offset``) that cover
    ``len(cost)`` items, cut where the running sum of their costs crosses each multiple of
    the total over ``parts`` (items not yet measured cost the mean of the measured ones,
    or 1 when none is)."""
    count = len(cost)
    if count == 0:
        return []
    parts = max(1, min(parts, count))
    known = [c for c in cost if c is not None]
    fill = sum(known) / len(known) if known else 1.0
    weights = [fill if c is None else c for c in cost]
    total = sum(weights)
    cuts, acc = [0], 0.0
    for i, w in enumerate(weights):
        # cut before item i when the sum so far passes the next share by more than half of
        # item i, leaving at least one item for each part still to come
        share = total * len(cuts) / parts
        if (len(cuts) < parts and i > cuts[-1] and acc + w / 2 > share
                and count - i >= parts - len(cuts)):
            cuts.append(i)
        acc += w
    cuts.append(count)
    return [(offset + lo, offset + hi) for lo, hi in zip(cuts, cuts[1:], strict=False)]


def parallel(call: Callable[..., None], items: list[tuple], threads: int | None = None
             ) -> None:
    """``call(*item)`` for every item, on the kernels' thread pool with at most ``threads``
    (default ``torch.get_num_threads()``) at once: calls into a ctypes library release the
    GIL, so they run in parallel.

    If waiting is interrupted (Ctrl-C raises KeyboardInterrupt here), the calls already
    running are waited for before the exception goes on: they write into the caller's
    tensors, which must not be freed under them."""
    workers = min(threads or torch.get_num_threads(), len(items))
    if workers <= 1:
        for item in items:
            call(*item)
        return
    pool, futures = _pool(workers), []
    try:
        for item in items:
            futures.append(pool.submit(call, *item))
        for future in futures:
            future.result()
    except BaseException:
        for future in futures:
            future.cancel()
        wait(futures)
        raise


@functools.lru_cache(maxsize=4)
def _pool(workers: int) -> ThreadPoolExecutor:
    """A long-lived pool per thread count (threads idle between calls)."""
    return ThreadPoolExecutor(workers, thread_name_prefix="torchsoft-native")
