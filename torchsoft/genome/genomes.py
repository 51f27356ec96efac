"""A population's genomes: one body CPPN and one controller CPPN per individual.

Each individual of the co-optimisation of Cheney et al. (2018) carries two separate
networks: the body network paints materials onto the grid, the
controller network paints actuation phases and a frequency. Both are held as padded
tensors (`CPPN`), so a whole population, and many trials, are one batch.
"""

from __future__ import annotations

import dataclasses

import torch

from torchsoft.genome.cppn import CPPN
from torchsoft.types import Tensor

_FIELDS = tuple(f.name for f in dataclasses.fields(CPPN))
STATE_VERSION = 1


@dataclasses.dataclass(frozen=True, slots=True)
class Genomes:
    """N individuals' genomes, trial-major when they come from `variation.init_population`.

    Attributes:
        body: N body networks; outputs presence, muscle (and hard).
        control: N controller networks; outputs phase and frequency.
    """

    body: CPPN
    control: CPPN

    def __post_init__(self) -> None:
        if len(self.body) != len(self.control):
            raise ValueError(
                f"control: expected {len(self.body)} networks (as body), got {len(self.control)}"
            )

    def __len__(self) -> int:
        return len(self.body)

    @property
    def device(self) -> torch.device:
        return self.body.func.device

    def __getitem__(self, index) -> Genomes:
        """A gathered copy: index is an int, a slice, a LongTensor [N'] or a bool mask."""
        if isinstance(index, int):
            index = slice(index, index + 1) if index != -1 else slice(-1, None)
        return Genomes(self.body[index], self.control[index])

    def to(self, device: torch.device | str) -> Genomes:
        return Genomes(self.body.to(device), self.control.to(device))

    @staticmethod
    def cat(parts: list[Genomes]) -> Genomes:
        if not parts:
            raise ValueError("Genomes.cat: need at least one batch")
        return Genomes(CPPN.cat([p.body for p in parts]), CPPN.cat([p.control for p in parts]))

    def state_dict(self) -> dict[str, Tensor]:
        """Every tensor, by name ('body.func', ..., 'control.edge_mask'), for checkpoints."""
        out: dict[str, Tensor] = {"version": torch.tensor(STATE_VERSION)}
        for kind in ("body", "control"):
            net = getattr(self, kind)
            for name in _FIELDS:
                out[f"{kind}.{name}"] = getattr(net, name).clone()
        return out

    @staticmethod
    def from_state_dict(state: dict[str, Tensor]) -> Genomes:
        """Rebuild exactly what `state_dict` saved."""
        version = int(state.get("version", torch.tensor(-1)))
        if version != STATE_VERSION:
            raise ValueError(f"version: expected genome state version {STATE_VERSION}, "
                             f"got {version}")
        nets = {}
        for kind in ("body", "control"):
            missing = [f"{kind}.{n}" for n in _FIELDS if f"{kind}.{n}" not in state]
            if missing:
                raise ValueError(f"state: missing keys {missing}")
            nets[kind] = CPPN(*(state[f"{kind}.{n}"].clone() for n in _FIELDS))
        return Genomes(nets["body"], nets["control"])
