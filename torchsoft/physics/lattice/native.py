"""The fused CPU kernel: build it once with the system C++ compiler, call it via ctypes.

``native_step.cpp`` is compiled on first use (a few seconds) into a per-machine cache
(``$TORCHSOFT_CACHE`` or ``~/.cache/torchsoft``) keyed by the source, the flags and the
CPU. The kernel needs no PyTorch headers. ctypes releases the GIL during a call, so
tiles of robots run in parallel on ``torch.get_num_threads()`` Python threads.
"""

from __future__ import annotations

import bisect
import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice.lattice import Lattice, pad_cells

SOURCE = Path(__file__).with_name("native_step.cpp")
# -fopenmp-simd honours the kernel's `omp simd` loops without an OpenMP runtime;
# -ffp-contract=off keeps SIMD lanes and scalar tails bit-identical (no FMA contraction).
FLAGS = ["-O3", "-march=native", "-mprefer-vector-width=512", "-fopenmp-simd",
         "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared", "-std=c++17"]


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


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The compiled kernel, or None when no C++ compiler is available."""
    compiler = shutil.which(os.environ.get("CXX", "g++")) or shutil.which("c++")
    if compiler is None:
        return None
    key = hashlib.sha256(
        SOURCE.read_bytes() + " ".join(FLAGS).encode() + compiler.encode() + _cpu_id().encode()
    ).hexdigest()[:16]
    target = _cache_dir() / f"native_step-{key}.so"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError:  # e.g. a read-only home: build into the temp folder instead
        target = Path(tempfile.gettempdir()) / "torchsoft-native-cache" / target.name
        target.parent.mkdir(parents=True, exist_ok=True)
    if not target.exists():
        fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".so")
        os.close(fd)
        try:
            subprocess.run([compiler, *FLAGS, str(SOURCE), "-o", tmp], check=True,
                           capture_output=True, text=True)
            os.replace(tmp, target)  # atomic: concurrent builders race harmlessly
        except (subprocess.CalledProcessError, OSError):
            if os.path.exists(tmp):
                os.unlink(tmp)
            return None
    lib = ctypes.CDLL(str(target))
    for name in ("torchsoft_steps_f32", "torchsoft_steps_f64"):
        fn = getattr(lib, name)
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64,
                       ctypes.c_int64, ctypes.c_int64, ctypes.c_int64]
        fn.restype = None
    return lib


def available() -> bool:
    return library() is not None


class NativeStepper:
    """Advances a chunk's state in place, many steps per call, tile by tile."""

    def __init__(self, lat: Lattice, cfg: SimConfig, tile: int = 32):
        lib = library()
        if lib is None:
            raise RuntimeError("backend: 'native' needs a C++ compiler (g++); use 'eager'")
        dtype = lat.rest_x.dtype
        self._fn = lib.torchsoft_steps_f64 if dtype == torch.float64 else lib.torchsoft_steps_f32
        X, Y, Z = lat.grid
        B = lat.batch_size

        def padded(cell: torch.Tensor) -> torch.Tensor:
            return pad_cells(cell).contiguous()

        self._keep = [
            padded(lat.cell_k), padded(lat.cell_c), padded(lat.actuation),
            padded(lat.sin_phase), padded(lat.cos_phase),
            lat.inv_mass.contiguous(), lat.movable.contiguous(), lat.global_c.contiguous(),
            lat.contact_k.contiguous(), lat.contact_c.contiguous(),
            lat.dt.double().contiguous(), lat.frequency.double().contiguous(),
            lat.end_steps.long().contiguous(),
        ]
        self._dims = (ctypes.c_int64 * 4)(X, Y, Z, B)
        gx, gy, gz = cfg.gravity
        self._scal = (ctypes.c_double * 8)(cfg.settle_time, cfg.voxel_size, gx, gy, gz,
                                           cfg.static_friction, cfg.kinetic_friction,
                                           1.0 if cfg.floor else 0.0)
        self._threads = max(1, torch.get_num_threads())
        self._tile = tile
        self._ends = lat.end_steps.long().tolist()
        self._sorted = all(a <= b for a, b in zip(self._ends, self._ends[1:], strict=False))
        B = len(self._ends)
        count = self._threads * -(-B // (tile * self._threads))
        size = -(-B // count)
        self._fixed = [(b0, min(size, B - b0)) for b0 in range(0, B, size)]
        self._tilings: dict[int, list[tuple[int, int, int]]] = {}

    def _tiling(self, k0: int) -> list[tuple[int, int, int]]:
        """Tiles (b0, nb, last step) of the robots still running at step k0.

        Callers sort robots by duration, so the finished robots are a prefix. While more
        than ``tile`` per thread run, the tiles are the fixed ones (at most ``tile``
        robots, a multiple of the thread count of them), the first trimmed to its running
        robots; below that, the running robots are split evenly, one tile per thread, so
        that small batches keep every thread busy to the end. A robot's arithmetic does
        not depend on its tile, so re-tiling changes no result.
        """
        first = bisect.bisect_right(self._ends, k0) if self._sorted else 0
        if first not in self._tilings:
            B = len(self._ends)
            live = B - first
            if live > self._tile * self._threads:
                spans = [(max(b0, first), b0 + nb) for b0, nb in self._fixed if b0 + nb > first]
            else:
                size = -(-live // self._threads) if live else 1
                spans = [(b0, min(b0 + size, B)) for b0 in range(first, B, size)]
            self._tilings[first] = [(b0, b1 - b0, max(self._ends[b0:b1])) for b0, b1 in spans]
        return self._tilings[first]

    def advance(self, x: torch.Tensor, v: torch.Tensor, frozen: torch.Tensor, k0: int,
                n: int) -> None:
        """Step x and v (contiguous [3, NX, NY, NZ, B]) in place from step k0 by n steps."""
        if n <= 0:
            return
        frozen_u8 = frozen.to(torch.uint8).contiguous()
        ptrs = (ctypes.c_void_p * 16)(x.data_ptr(), v.data_ptr(),
                                      *[t.data_ptr() for t in self._keep], frozen_u8.data_ptr())

        tiles = self._tiling(k0)

        def run(tile: tuple[int, int, int]) -> None:
            b0, nb, last = tile
            steps = min(n, last - k0)
            if steps > 0:
                self._fn(self._dims, ptrs, self._scal, k0, steps, b0, nb)

        workers = min(self._threads, len(tiles))
        if workers <= 1:
            for tile in tiles:
                run(tile)
        else:
            list(_pool(workers).map(run, tiles))


@functools.lru_cache(maxsize=4)
def _pool(workers: int) -> ThreadPoolExecutor:
    """A long-lived pool per thread count (threads idle between calls)."""
    return ThreadPoolExecutor(workers, thread_name_prefix="torchsoft-native")
