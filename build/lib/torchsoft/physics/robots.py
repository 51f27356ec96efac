"""The physics input: a batch of voxel robots on one X*Y*Z grid.

A robot is a grid of material codes (0 empty, 1 passive tissue, 2 muscle, 3 hard),
a per-cell actuation phase in cycles, one actuation frequency in Hz, and an optional
mask of voxels clamped in place. A robot with a closed-loop controller (controller
``neural``, torchsoft.control.neural) carries a synapse matrix per cell instead of using
its phases; the frequency is then its CPG's. Grid cell (i, j, k) has its centre at
((i+.5)L, (j+.5)L, (k+.5)L) before the body is lowered onto the floor.
"""

from __future__ import annotations

import dataclasses

import torch

from torchsoft.control.neural import N_SYNAPSES
from torchsoft.types import HARD, MATERIAL_CODES, MUSCLE, Tensor

ALLOWED_DEVICES = "'cpu', 'cuda', 'cuda:N'"


def resolve_device(device: str | torch.device) -> torch.device:
    """Parse a device name, raising ValueError for unknown or unavailable devices."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device: unknown device {device!r}; allowed: {ALLOWED_DEVICES}") from err
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"device: unsupported device {device!r}; allowed: {ALLOWED_DEVICES}")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device: {device!r} requested but CUDA is not available; use 'cpu'")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(
                f"device: {device!r} does not exist; "
                f"{torch.cuda.device_count()} CUDA device(s) found"
            )
    return dev


@dataclasses.dataclass(frozen=True, slots=True)
class Robots:
    """A batch of B voxel robots.

    Attributes:
        material: [B, X, Y, Z] int, 0 empty, 1 passive, 2 muscle, 3 hard.
        phase: [B, X, Y, Z] float, actuation phase offset in cycles.
        frequency: [B] float, actuation frequency in Hz, > 0.
        fixed: [B, X, Y, Z] bool or None, voxels clamped in place.
        synapses: [B, X, Y, Z, 16] float, entries -1, 0 or +1, or None: each voxel's
            network weights (torchsoft.control.neural); None for the phase controller.
            A batch is all of one kind.
    """

    material: Tensor
    phase: Tensor
    frequency: Tensor
    fixed: Tensor | None = None
    synapses: Tensor | None = None

    def __post_init__(self) -> None:
        m, p, f, fx = self.material, self.phase, self.frequency, self.fixed
        for name, value in (("material", m), ("phase", p), ("frequency", f)):
            if not isinstance(value, torch.Tensor):
                raise ValueError(f"{name}: expected a torch.Tensor, got {type(value).__name__}")
        if m.dim() != 4:
            raise ValueError(f"material: expected shape [B, X, Y, Z], got {list(m.shape)}")
        if min(m.shape) < 1:
            raise ValueError(f"material: every dimension must be >= 1, got {list(m.shape)}")
        if m.dtype.is_floating_point or m.dtype.is_complex or m.dtype == torch.bool:
            raise ValueError(f"material: expected an integer tensor, got {m.dtype}")
        bad = ~torch.isin(m, torch.tensor(MATERIAL_CODES, device=m.device, dtype=m.dtype))
        if bool(bad.any()):
            code = int(m[bad][0])
            raise ValueError(
                f"material: unknown material code {code}; "
                "allowed: 0 empty, 1 passive, 2 muscle, 3 hard"
            )
        if p.shape != m.shape:
            raise ValueError(
                f"phase: expected shape {list(m.shape)} (as material), got {list(p.shape)}")
        if not p.dtype.is_floating_point or not bool(torch.isfinite(p).all()):
            raise ValueError("phase: expected a finite floating-point tensor (cycles)")
        if f.shape != (m.shape[0],):
            raise ValueError(
                f"frequency: expected shape [{m.shape[0]}] (one per robot), got {list(f.shape)}")
        if not f.dtype.is_floating_point:
            raise ValueError(f"frequency: expected a floating-point tensor (Hz), got {f.dtype}; "
                             "e.g. torch.tensor([7.0])")
        if not bool((torch.isfinite(f) & (f > 0)).all()):
            raise ValueError("frequency: every value must be a finite number of Hz > 0")
        if fx is not None:
            if not isinstance(fx, torch.Tensor) or fx.shape != m.shape or fx.dtype != torch.bool:
                raise ValueError(f"fixed: expected a bool tensor of shape {list(m.shape)} or None")
        w = self.synapses
        if w is not None:
            if not isinstance(w, torch.Tensor) or w.shape != (*m.shape, N_SYNAPSES) \
                    or not w.dtype.is_floating_point:
                raise ValueError(f"synapses: expected a float tensor of shape "
                                 f"{[*m.shape, N_SYNAPSES]} or None")
            if not bool(((w == -1) | (w == 0) | (w == 1)).all()):
                raise ValueError("synapses: every entry must be -1, 0 or +1")
        for name, value in (("phase", p), ("frequency", f), ("fixed", fx), ("synapses", w)):
            if value is not None and value.device != m.device:
                raise ValueError(f"{name}: on {value.device}, but material is on {m.device}")

    @property
    def batch_size(self) -> int:
        return self.material.shape[0]

    @property
    def grid(self) -> tuple[int, int, int]:
        return tuple(self.material.shape[1:])  # type: ignore[return-value]

    @property
    def device(self) -> torch.device:
        return self.material.device

    @property
    def present(self) -> Tensor:
        """[B, X, Y, Z] bool, cells that hold a voxel."""
        return self.material > 0

    @property
    def has_hard(self) -> Tensor:
        """[B] bool, robots with at least one hard voxel."""
        return (self.material == HARD).flatten(1).any(1)

    @property
    def controller(self) -> str:
        """'neural' when the robots carry synapses, else 'phase'."""
        return "phase" if self.synapses is None else "neural"

    @property
    def muscle(self) -> Tensor:
        """[B, X, Y, Z] bool."""
        return self.material == MUSCLE

    def to(self, device: str | torch.device) -> Robots:
        dev = resolve_device(device)
        return Robots(
            material=self.material.to(dev),
            phase=self.phase.to(dev),
            frequency=self.frequency.to(dev),
            fixed=None if self.fixed is None else self.fixed.to(dev),
            synapses=None if self.synapses is None else self.synapses.to(dev),
        )

    def __getitem__(self, index) -> Robots:
        """Select robots along the batch axis (int, slice, index or bool tensor)."""
        if isinstance(index, int):
            index = slice(index, index + 1) if index != -1 else slice(-1, None)
        return Robots(
            material=self.material[index],
            phase=self.phase[index],
            frequency=self.frequency[index],
            fixed=None if self.fixed is None else self.fixed[index],
            synapses=None if self.synapses is None else self.synapses[index],
        )

    def __len__(self) -> int:
        return self.batch_size

    @staticmethod
    def cat(parts: list[Robots]) -> Robots:
        """Concatenate batches on the same grid."""
        if not parts:
            raise ValueError("Robots.cat: need at least one batch")
        grids = {r.grid for r in parts}
        if len(grids) != 1:
            raise ValueError(f"Robots.cat: all batches must share one grid, got {sorted(grids)}")
        kinds = {r.controller for r in parts}
        if len(kinds) != 1:
            raise ValueError("Robots.cat: all batches must have one controller kind (all with "
                             "synapses or none), got phase and neural")
        any_fixed = any(r.fixed is not None for r in parts)
        fixed = None
        if any_fixed:
            fixed = torch.cat(
                [r.fixed if r.fixed is not None else torch.zeros_like(r.material, dtype=torch.bool)
                 for r in parts]
            )
        return Robots(
            material=torch.cat([r.material for r in parts]),
            phase=torch.cat([r.phase for r in parts]),
            frequency=torch.cat([r.frequency for r in parts]),
            fixed=fixed,
            synapses=None if parts[0].synapses is None
            else torch.cat([r.synapses for r in parts]),
        )
