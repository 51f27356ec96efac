"""Age-fitness Pareto evolution with morphological or controller protection (docs/design.md).

Modules: ``selection`` (domination rank), ``ages`` (protection rules), ``streams``
(per-trial generators), ``population`` (the batched state), ``step`` (one generation),
``checkpoint`` (atomic save/load), ``settings`` (run settings), ``run`` (a whole run).
"""

from torchsoft.evolution.ages import PROTECTIONS, MorphologyTable, child_births
from torchsoft.evolution.selection import (
    dominates,
    domination_rank,
    select_survivors,
    selection_order,
)
from torchsoft.evolution.settings import (
    EvolveSettings,
    LogSettings,
    Treatment,
    treatments_of,
    validate,
)

__all__ = [
    "PROTECTIONS",
    "EvolveSettings",
    "LogSettings",
    "MorphologyTable",
    "Treatment",
    "child_births",
    "dominates",
    "domination_rank",
    "select_survivors",
    "selection_order",
    "treatments_of",
    "validate",
]
