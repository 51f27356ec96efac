"""Phenotypes: CPPN outputs -> voxel materials, connectivity, viability, morphology ids.

After Cheney et al. 2018. The pure tensor modules (connectivity, viability, identity,
morphology) come first: the genome package imports them to judge mutants, and
`express`, which imports the genome package, comes last.
"""

from torchsoft.body.connectivity import component_labels, largest_component
from torchsoft.body.identity import morph_id
from torchsoft.body.morphology import (
    frequency_from_outputs,
    material_from_outputs,
    phase_from_outputs,
)
from torchsoft.body.viability import is_viable, viability_counts

# isort: split
# express imports the genome package, which imports the modules above: keep it last.
from torchsoft.body.express import develop, express

__all__ = [
    "component_labels",
    "develop",
    "express",
    "frequency_from_outputs",
    "is_viable",
    "largest_component",
    "material_from_outputs",
    "morph_id",
    "phase_from_outputs",
    "viability_counts",
]
