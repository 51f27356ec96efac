"""The lattice's fused CPU kernel (native_step.cpp), called via ctypes tile by tile
(the build and the tiles: physics/cpu_kernel.py)."""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import torch

from torchsoft.physics import cpu_kernel
from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice.lattice import Lattice, pad_cells

SOURCE = Path(__file__).with_name("native_step.cpp")


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The compiled kernel, or None when no C++ compiler is available."""
    return cpu_kernel.load_steps(SOURCE, "torchsoft_steps")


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
        self._tiles = cpu_kernel.Tiles(lat.end_steps.long().tolist(), tile)

    def advance(self, x: torch.Tensor, v: torch.Tensor, frozen: torch.Tensor, k0: int,
                n: int) -> None:
        """Step x and v (contiguous [3, NX, NY, NZ, B]) in place from step k0 by n steps."""
        if n <= 0:
            return
        frozen_u8 = frozen.to(torch.uint8).contiguous()
        ptrs = (ctypes.c_void_p * 16)(x.data_ptr(), v.data_ptr(),
                                      *[t.data_ptr() for t in self._keep], frozen_u8.data_ptr())

        def call(b0: int, nb: int, k: int, steps: int) -> None:
            self._fn(self._dims, ptrs, self._scal, k, steps, b0, nb)

        self._tiles.run(call, k0, n)
