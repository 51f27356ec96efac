"""Variation: where genotype meets phenotype.

Initial populations are redrawn until every body is viable, and a mutation is retried
until the child's phenotype differs from its parent's, after Cheney et al. (2018) and
the authors' code (ncheney/morphological-innovation-protection). Both rules need the
phenotype, so they live here, one floor above `torchsoft.genome` (networks and their
edits) and `torchsoft.body` / `torchsoft.control` (what the networks' outputs become):
genome knows only networks.
"""

from torchsoft.variation.mutation import (
    KIND_BODY,
    KIND_CONTROL,
    KIND_INIT,
    MutationReport,
    init_population,
    mutate,
)

__all__ = ["KIND_BODY", "KIND_CONTROL", "KIND_INIT", "MutationReport", "init_population",
           "mutate"]
