"""Genomes: two CPPNs per individual (body, controller) and their mutation.

SPEC section 2, after Cheney et al. (2018). `cppn` holds networks as padded
tensors and evaluates a whole population in one pass; `operators` are the six
graph edits; `mutation` builds initial networks and mutates with phenotype-change
retries.
"""

from torchsoft.genome.config import GenomeConfig
from torchsoft.genome.cppn import CPPN, FUNCTION_NAMES, INPUT_NAMES, evaluate, grid_inputs
from torchsoft.genome.genomes import Genomes

# isort: split
# mutation imports torchsoft.body, whose express imports the modules above: keep it last.
from torchsoft.genome.mutation import (
    KIND_BODY,
    KIND_CONTROL,
    KIND_INIT,
    MutationReport,
    init_population,
    mutate,
    random_network,
)
from torchsoft.genome.operators import OPERATOR_NAMES

__all__ = [
    "CPPN",
    "FUNCTION_NAMES",
    "INPUT_NAMES",
    "KIND_BODY",
    "KIND_CONTROL",
    "KIND_INIT",
    "OPERATOR_NAMES",
    "GenomeConfig",
    "Genomes",
    "MutationReport",
    "evaluate",
    "grid_inputs",
    "init_population",
    "mutate",
    "random_network",
]
