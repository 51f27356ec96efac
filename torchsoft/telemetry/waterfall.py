"""The rainbow waterfall (Cheney et al. 2018, fig. 4): every survivor's fitness each
generation, one stable random colour per morphology.

Archetype, chosen by measuring (``tests/telemetry/bench_waterfall.py``, a 5000-generation
R=5 trial, P=25, ~30 000 morphologies): the waterfall is ONE entity, ``waterfall``, whose
``Scalars`` hold the P survivors of each generation (P series, drawn as ``SeriesPoints``)
and whose per-point ``colors`` change over time with the morphology. An entity per
morphology (the obvious alternative) gives one chunk and one plot series per morphology:
tens of thousands of entities, a legend of tens of thousands of rows, a file several times
larger and a slower viewer. Points in a 2D view have no axes and need an aspect hack.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = 0x9E3779B97F4A7C15
_MASK = (1 << 64) - 1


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
    h = _splitmix64(np.asarray(morph, dtype=np.int64).view(np.uint64))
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


def pareto_front(age: np.ndarray, fitness: np.ndarray) -> np.ndarray:
    """[N] bool: not dominated in (younger-or-equal age, higher-or-equal fitness).

    Individual i dominates j when age_i <= age_j and fitness_i >= fitness_j, one strictly.
    Sorting by age, then fitness descending, the front are the points whose fitness beats
    every younger (or equally old and fitter) point's: one cumulative maximum.
    """
    order = np.lexsort((-fitness, age))  # [N]
    f = fitness[order]
    prev = np.concatenate([[-np.inf], np.maximum.accumulate(f)[:-1]])
    on = f > prev
    out = np.zeros(len(age), dtype=bool)
    out[order] = on
    return out
