"""From CPPN output fields to a robot's material, phase and frequency (Cheney et al. 2018).

Body network outputs, per cell: presence, muscle (and, optionally, hard).
- A cell with presence > 0 holds a voxel; only the largest face-connected component
  of those cells is kept.
- A kept voxel is hard when the hard output is used and > 0 (the original code
  tested hard first), else muscle when muscle > 0, else passive tissue.

Controller network outputs, per cell: phase, in cycles, in (-1, 1), used as is; and
frequency, averaged over every cell of the grid into one global
f = 7.5 + 5 * clip(mean, -0.5, 0.5) Hz, i.e. 5 to 10 Hz (the authors' code).

These functions take output tensors, not genomes, so the genome package can judge
mutants without importing the rest of this package.
"""

from __future__ import annotations

import torch

from torchsoft.body.connectivity import largest_component
from torchsoft.types import EMPTY, HARD, MUSCLE, PASSIVE, Tensor


def material_from_outputs(body_out: Tensor, resolution: int) -> Tensor:
    """Material codes from body network outputs, largest component only.

    Args:
        body_out: [B, O, G] body network outputs (O = 2, or 3 with hard), G = R^3.
        resolution: R.

    Returns:
        [B, R, R, R] int64 material codes.
    """
    b, o, _ = body_out.shape
    grid = (b, resolution, resolution, resolution)
    present = largest_component((body_out[:, 0] > 0).view(grid))
    out = body_out.view(b, o, resolution, resolution, resolution)
    tissue = torch.where(out[:, 1] > 0, MUSCLE, PASSIVE)
    if o > 2:
        tissue = torch.where(out[:, 2] > 0, HARD, tissue)
    return torch.where(present, tissue, EMPTY).long()


def phase_from_outputs(control_out: Tensor, resolution: int) -> Tensor:
    """[B, 2, G] controller outputs -> [B, R, R, R] phase in cycles."""
    b = control_out.shape[0]
    return control_out[:, 0].reshape(b, resolution, resolution, resolution)


def frequency_from_outputs(control_out: Tensor, base: float = 7.5, gain: float = 5.0) -> Tensor:
    """[B, 2, G] controller outputs -> [B] Hz, base + gain * clip(mean, -0.5, 0.5)."""
    mean = control_out[:, 1].double().mean(1)
    return (base + gain * mean.clamp(-0.5, 0.5)).to(control_out.dtype)
