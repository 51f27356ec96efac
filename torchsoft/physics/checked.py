"""A model's ``run`` from its ``advance`` and ``contain``: stepping with divergence checks.

The lattice and the beam model's eager path step in Python and check between calls; the
beam model's native kernel checks inside its calls instead (beam/model.py). This sits
below both models, which import it, and below physics/model.py, the table of models.
"""

from __future__ import annotations

from typing import Any

from torchsoft.types import Tensor


def run_checked(model: Any, state: Any, diverged: Tensor, k0: int, n: int,
                check_every: int) -> tuple[Any, Tensor]:
    """``model.run`` from ``advance`` and ``contain``: n steps from step k0, the diverged
    robots frozen, with ``contain`` at every multiple of ``check_every`` on the way (a
    robot that diverges is reset and frozen there)."""
    k, end = k0, k0 + n
    while k < end:
        stop = min(end, (k // check_every + 1) * check_every)
        state = model.advance(state, diverged, k, stop - k)
        k = stop
        if k % check_every == 0:
            state, diverged = model.contain(state, diverged)
    return state, diverged
