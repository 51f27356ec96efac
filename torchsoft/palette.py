"""The colours of torchsoft: materials (viewer, figures, docs) and morphologies.

**Materials** follow the VoxCad convention of the paper's figures and the authors' VXA
files: actuated muscle is red (VoxCad's ``Active_+``, RGB (1, 0, 0)), passive soft tissue
cyan (``Passive_Soft``, (0, 1, 1)). Hard tissue is ``Passive_Hard``'s role; VoxCad draws it
pure blue, which reads as "passive" next to cyan, so it is a dark slate grey here. The
tones are softened a little so that shaded boxes keep their edges.

In a gait, a muscle's colour follows its current linear expansion
s(t) = 1 + a·sin(2π(f·t + phase)) (Cheney et al. 2018's robot encoding): dark red when contracted
(s = 1 - a), the base red at rest, and a pale coral when expanded (s = 1 + a).

**Morphologies** get a stable random bright colour from a hash of their id
(:func:`morph_colors`), the rainbow waterfall's colours, the same in the viewer and in
the figures.
"""

from __future__ import annotations

import numpy as np

from torchsoft.types import EMPTY, HARD, MATERIAL_NAMES, MUSCLE, PASSIVE

# uint8 RGB per material code; EMPTY is never drawn.
MATERIAL_RGB = {
    EMPTY: (0, 0, 0),
    PASSIVE: (60, 200, 225),
    MUSCLE: (215, 45, 35),
    HARD: (75, 85, 100),
}
# The champion gaits' lanes, in order: distinct hues (after Okabe and Ito's colour-blind-safe
# set, without its yellow, the trails' colour, and with its blue lightened) that read on the
# viewer's dark theme and on a light one; a gait's label and its distance curve share one.
GAIT_RGB = ((86, 180, 233), (230, 159, 0), (0, 158, 115), (204, 121, 167), (213, 94, 0),
            (110, 150, 255), (170, 170, 170))
MUSCLE_CONTRACTED = (105, 10, 10)
MUSCLE_EXPANDED = (255, 170, 140)
_LUT = np.array([MATERIAL_RGB[c] for c in sorted(MATERIAL_RGB)], dtype=np.uint8)  # [4, 3]


def material_colors(material: np.ndarray) -> np.ndarray:
    """[..., 3] uint8 colours of [...] material codes (0 empty, 1 passive, 2 muscle, 3 hard)."""
    material = np.asarray(material)
    if material.size and (material.min() < 0 or material.max() >= len(_LUT)):
        raise ValueError(f"material: codes must be in {sorted(MATERIAL_RGB)}, got "
                         f"{sorted(set(np.unique(material).tolist()) - set(MATERIAL_RGB))}")
    return _LUT[material]


def material_legend() -> list[tuple[str, tuple[float, float, float]]]:
    """(name, RGB in [0, 1]) of every drawn material, for figure legends."""
    return [(MATERIAL_NAMES[c], tuple(v / 255.0 for v in MATERIAL_RGB[c]))
            for c in (MUSCLE, PASSIVE, HARD)]


def muscle_shade(expansion: np.ndarray, amplitude: float) -> np.ndarray:
    """[..., 3] uint8 muscle colours for [...] linear expansions s in [1 - a, 1 + a].

    Args:
        expansion: the size factor s(t) of each muscle voxel.
        amplitude: a, the actuation amplitude (``SimConfig.amplitude``).
    """
    u = np.clip((np.asarray(expansion, dtype=np.float64) - 1.0) / max(amplitude, 1e-12),
                -1.0, 1.0)[..., None]  # [..., 1] in [-1, 1]
    base = np.asarray(MATERIAL_RGB[MUSCLE], dtype=np.float64)
    lo, hi = np.asarray(MUSCLE_CONTRACTED, float), np.asarray(MUSCLE_EXPANDED, float)
    rgb = np.where(u < 0, base + (base - lo) * u, base + (hi - base) * u)
    return (rgb + 0.5).astype(np.uint8)


_GOLDEN = 0x9E3779B97F4A7C15


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """A 64-bit mix of each value (the SplitMix64 finaliser), vectorised on uint64."""
    with np.errstate(over="ignore"):
        z = x.astype(np.uint64) + np.uint64(_GOLDEN)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def morph_colors(morph: np.ndarray) -> np.ndarray:
    """[N, 3] uint8: a stable, bright random colour per morphology id.

    The hue is uniform in [0, 1) from a hash of the id, so colours do not depend on the
    run, the trial or the order in which morphologies appear.
    """
    h = _splitmix64(np.asarray(morph, dtype=np.int64).reshape(-1).view(np.uint64))
    hue = (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)  # [N] in [0, 1)
    sat = 0.65 + 0.35 * ((h & np.uint64(0xFF)).astype(np.float64) / 255.0)
    val = 0.75 + 0.25 * (((h >> np.uint64(8)) & np.uint64(0xFF)).astype(np.float64) / 255.0)
    return (_hsv_to_rgb(hue, sat, val) * 255.0 + 0.5).astype(np.uint8)


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    table = np.stack([np.stack(c, -1) for c in
                      ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))])
    return table[i, np.arange(len(h))]  # [N, 3]


def gait_color(k: int) -> tuple[int, int, int]:
    """The colour of the k-th champion gait of a recording (k >= 0), cycling GAIT_RGB."""
    return GAIT_RGB[k % len(GAIT_RGB)]
