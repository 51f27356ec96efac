"""The evolving population of every trial, as one frozen batch of tensors."""

from __future__ import annotations

import dataclasses

import torch

from torchsoft.evolution.ages import MorphologyTable
from torchsoft.genome import Genomes
from torchsoft.types import Tensor

# Per-individual tensor fields, all [T, P].
FIELDS = ("ids", "parent_ids", "morph", "kind", "voxels_changed", "birth", "fitness",
          "diverged", "valid", "synapses_changed")
OPTIONAL = ("synapses_changed",)  # checkpoints before it existed load it as zeros


@dataclasses.dataclass(frozen=True)
class Population:
    """P individuals in each of T trials; individual (t, j) has genome ``t * P + j``.

    Attributes:
        generation: the last generation whose selection made this population.
        genomes: T*P genomes, trial-major.
        ids: [T, P] int64, unique inside a trial, increasing with birth order.
        parent_ids: [T, P] int64, -1 for the initial population.
        morph: [T, P] int64 morphology id (hash of the voxel labels).
        kind: [T, P] int64 mutation that made it, 0 init, 1 body, 2 control.
        voxels_changed: [T, P] int64 voxel labels changed from the parent.
        birth: [T, P] int64 birth generation; age at generation g is g - birth.
        fitness: [T, P] float64, -inf for invalid individuals.
        diverged: [T, P] bool, the simulation blew up.
        valid: [T, P] bool, viable and simulated to a finite fitness.
        table: each trial's shape table (shape -> age at its latest evaluation).
        synapses_changed: [T, P] int64 synapse entries changed from the parent (controller
            'neural'; 0 otherwise).
    """

    generation: int
    genomes: Genomes
    ids: Tensor
    parent_ids: Tensor
    morph: Tensor
    kind: Tensor
    voxels_changed: Tensor
    birth: Tensor
    fitness: Tensor
    diverged: Tensor
    valid: Tensor
    table: MorphologyTable
    synapses_changed: Tensor | None = None

    def __post_init__(self) -> None:
        if self.synapses_changed is None:
            object.__setattr__(self, "synapses_changed", torch.zeros_like(self.kind))

    @property
    def trials(self) -> int:
        return self.ids.shape[0]

    @property
    def size(self) -> int:
        return self.ids.shape[1]

    def age(self, generation: int | None = None) -> Tensor:
        """[T, P] int64 ages at ``generation`` (default: this population's)."""
        g = self.generation if generation is None else generation
        return g - self.birth

    def best(self) -> Tensor:
        """[T] int64 index of each trial's fittest valid individual (0 if none is valid)."""
        f = torch.where(self.valid, self.fitness, torch.full_like(self.fitness, -torch.inf))
        return torch.argmax(f, dim=1)

    def state_dict(self) -> dict[str, object]:
        out: dict[str, object] = {name: getattr(self, name).cpu() for name in FIELDS}
        out["generation"] = self.generation
        out["genomes"] = {k: v.cpu() for k, v in self.genomes.state_dict().items()}
        out["table"] = self.table.state_dict()
        return out

    @staticmethod
    def from_state_dict(d: dict, device: torch.device | str = "cpu") -> Population:
        return Population(
            generation=int(d["generation"]),
            genomes=Genomes.from_state_dict(d["genomes"]).to(device),
            table=MorphologyTable.from_state_dict(d["table"], device),
            **{name: d[name].to(device) for name in FIELDS if name in d or name not in OPTIONAL},
        )
