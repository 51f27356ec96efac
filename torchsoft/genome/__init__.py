"""Genomes: two CPPNs per individual (body, controller), and their edits.

After Cheney et al. (2018). `cppn` holds networks as padded
tensors and evaluates a whole population in one pass; `operators` are the six
graph edits on one host-side network; `rows` moves networks between the two;
`draws` gives each trial its random numbers and initial networks. Genome knows only
networks: the rules that need a phenotype (viable initial bodies, retry until the
phenotype changes) are in `torchsoft.variation`.
"""

from torchsoft.genome.config import GenomeConfig
from torchsoft.genome.cppn import CPPN, FUNCTION_NAMES, INPUT_NAMES, evaluate, grid_inputs
from torchsoft.genome.draws import random_network
from torchsoft.genome.genomes import Genomes
from torchsoft.genome.operators import OPERATOR_NAMES

__all__ = [
    "CPPN",
    "FUNCTION_NAMES",
    "INPUT_NAMES",
    "OPERATOR_NAMES",
    "GenomeConfig",
    "Genomes",
    "evaluate",
    "grid_inputs",
    "random_network",
]
