"""The rainbow waterfall (Cheney et al. 2018, fig. 4): every survivor's fitness each
generation, one stable random colour per morphology (:func:`torchsoft.palette.morph_colors`).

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
import rerun as rr

from torchsoft.palette import morph_colors


def send_waterfall(stream: rr.RecordingStream, gens: np.ndarray, fitness: np.ndarray,
                   morph: np.ndarray, entity: str = "waterfall") -> None:
    """Log G generations of P survivors as one column chunk each for values and colours.

    Args:
        stream: the recording.
        gens: [G] generations.
        fitness: [G, P] survivors' fitness (non-finite values are left out of the plot).
        morph: [G, P] their morphology ids.
    """
    g, p = fitness.shape
    fit = np.where(np.isfinite(fitness), fitness, np.nan)
    index = [rr.TimeColumn("generation", sequence=gens)]
    stream.send_columns(entity, indexes=index,
                        columns=rr.Scalars.columns(scalars=fit.reshape(-1)).partition([p] * g))
    stream.send_columns(entity, indexes=index,
                        columns=rr.SeriesPoints.columns(
                            colors=morph_colors(morph.reshape(-1))).partition([p] * g))
