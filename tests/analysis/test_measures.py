"""Best fitness, best-so-far turnover and the age-zero trend on histories with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from torchsoft.analysis import (
    age_zero_points,
    best_per_generation,
    best_so_far_holders,
    best_so_far_turnover,
    linear_trend,
)

from .helpers import A, B, C, D, history

E = 500


def turnover_rows():
    """Best-so-far holders: A (g0, tie with E goes to the older id 0), B (g1), A again
    (g2, a new individual of the old shape). A tie at g3 (C) and a worse child at g4 (D)
    take nothing. Distinct holders: {A, B}."""
    return [
        (0, 0, -1, A, "init", 0, 1.0),
        (0, 1, -1, E, "init", 0, 1.0),
        (1, 0, -1, A, "init", 1, 1.0),
        (1, 2, 0, B, "body", 0, 2.0),
        (2, 2, 0, B, "body", 1, 2.0),
        (2, 3, 2, A, "body", 0, 3.0),
        (3, 3, 2, A, "body", 1, 3.0),
        (3, 4, 3, C, "body", 0, 3.0),
        (4, 3, 2, A, "body", 2, 3.0),
        (4, 5, 3, D, "body", 0, 2.5),
        (4, 6, 3, D, "control", 0, -np.inf),
    ]


def test_best_per_generation_is_the_row_maximum():
    gens, best = best_per_generation(history(turnover_rows()))
    assert gens.tolist() == [0, 1, 2, 3, 4]
    assert best.tolist() == [1.0, 2.0, 3.0, 3.0, 3.0]


def test_turnover_counts_distinct_holders_exactly():
    h = history(turnover_rows())
    gens, ids, morphs = best_so_far_holders(h)
    assert gens.tolist() == [0, 1, 2]
    assert ids.tolist() == [0, 2, 3]
    assert morphs.tolist() == [A, B, A]
    assert best_so_far_turnover(h) == 2


def test_turnover_of_a_single_unbeaten_morphology_is_one():
    rows = [(g, 0, -1, A, "init", g, 9.0) for g in range(4)]
    rows += [(g, 10 + g, 0, B + g, "body", 0, 1.0) for g in range(4)]
    assert best_so_far_turnover(history(rows)) == 1


def test_known_linear_age_zero_trend_is_recovered():
    rng = np.random.default_rng(0)
    gens = np.repeat(np.arange(200), 3)
    fit0 = 0.5 + 0.01 * gens + rng.normal(0, 0.05, len(gens))
    rows = [(int(g), i, -1, C, "body", 0, float(f)) for i, (g, f) in enumerate(zip(gens, fit0,
                                                                                   strict=True))]
    # older individuals with an opposite trend must be ignored
    rows += [(int(g), 10_000 + i, -1, D, "body", 5, 9.0 - 0.02 * g) for i, g in enumerate(gens)]
    x, y = age_zero_points(history(rows))
    assert len(x) == len(gens)
    trend = linear_trend(x, y)
    assert trend.slope == pytest.approx(0.01, rel=0.02)
    assert trend.intercept == pytest.approx(0.5, abs=0.02)
    assert trend.p < 1e-50


def test_age_zero_points_drop_diverged():
    rows = [(0, 0, -1, A, "init", 0, 1.0), (0, 1, -1, B, "init", 0, -np.inf)]
    x, y = age_zero_points(history(rows))
    assert x.tolist() == [0] and y.tolist() == [1.0]
