"""What the viewer shows of the closed-loop controller (controller 'neural').

- In a gait, a muscle is shaded by its network's output: its size factor 1 + a out, the
  expansion it is driven to (the phase controller's shading uses 1 + a sin(...)).
- The best morphology marks the voxels whose touch sensors read the floor at rest (the
  lowest layer of the body, on z = 0) with a thin pad beneath each.
"""

from __future__ import annotations

import numpy as np

from torchsoft.palette import muscle_shade

TOUCH_RGB = (255, 120, 0)
PAD_HEIGHT = 0.06  # voxels


def output_shades(outputs: np.ndarray, amplitude: float) -> np.ndarray:
    """[..., 3] uint8 muscle colours for network outputs [...] in [-1, 1]."""
    return muscle_shade(1.0 + amplitude * np.asarray(outputs, dtype=np.float64), amplitude)


def floor_contacts(material: np.ndarray) -> np.ndarray:
    """[X, Y, Z] bool, the voxels that rest on the floor (the body's lowest layer), whose
    touch sensors read +1 at the first network update."""
    present = material > 0
    if not present.any():
        return present
    lowest = int(np.nonzero(present.any(axis=(0, 1)))[0][0])
    touching = np.zeros_like(present)
    touching[:, :, lowest] = present[:, :, lowest]
    return touching


def touch_pads(material: np.ndarray,
               voxel_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres [V, 3], half sizes [V, 3] (metres) and colours [V, 3] of a thin pad under
    each floor-touching voxel of ``material``, placed as telemetry.voxels.morphology_boxes
    places the voxels (the grid on the floor at the origin, its lowest layer at z = 0)."""
    touching = floor_contacts(material)
    idx = np.argwhere(touching)  # [V, 3]
    centers = (idx + 0.5) * voxel_size
    centers[:, 2] = idx[:, 2] * voxel_size  # the bottom face of the voxel
    half = np.tile([0.4 * voxel_size, 0.4 * voxel_size, 0.5 * PAD_HEIGHT * voxel_size],
                   (len(idx), 1))
    colors = np.tile(np.asarray(TOUCH_RGB, dtype=np.uint8), (len(idx), 1))
    return centers, half, colors
