"""Ages for age-fitness selection, with morphological or controller protection.

Ages are stored as *birth generations*: an individual's age at generation g is
``g - birth``. Every individual then ages by one each generation for free, and a child
inherits its parent's age by inheriting its parent's birth (SPEC section 4, after
Cheney et al. 2018, "Scalable co-optimization of morphology and control in embodied
machines").

Protection rules for a child made at generation g:

* ``morph``: a body child whose voxel labels differ from its parent's in at least
  ``threshold * R**3`` cells *and* whose shape was never seen before in its trial is
  reborn (birth = g). A body child whose shape *was* seen before takes the larger of its
  own age and the age recorded for that shape.
* ``control``: a controller child is reborn.
* ``none``: children inherit; selection ignores age.

The age recorded for a shape is the oldest age any individual of that shape has had in
the trial, i.e. its earliest birth generation. :class:`MorphologyTable` keeps, per trial,
sorted morphology ids with their earliest birth.
"""

from __future__ import annotations

import dataclasses

import torch

from torchsoft.types import Tensor

PROTECTIONS = ("none", "morph", "control")
KIND_INIT, KIND_BODY, KIND_CONTROL = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class MorphologyTable:
    """Shapes seen so far in each trial.

    Attributes:
        keys: per trial, [K_t] int64 sorted morphology ids.
        births: per trial, [K_t] int64 earliest birth generation of each shape.
    """

    keys: tuple[Tensor, ...]
    births: tuple[Tensor, ...]

    @staticmethod
    def empty(trials: int, device: torch.device | str = "cpu") -> MorphologyTable:
        z = torch.zeros(0, dtype=torch.int64, device=device)
        return MorphologyTable(keys=(z,) * trials, births=(z,) * trials)

    def lookup(self, morph: Tensor) -> tuple[Tensor, Tensor]:
        """Which shapes were seen, and their recorded birth.

        Args:
            morph: [T, C] int64 morphology ids.

        Returns:
            seen [T, C] bool, birth [T, C] int64 (meaningful where seen).
        """
        seen, birth = [], []
        for keys, births, m in zip(self.keys, self.births, morph, strict=True):
            if keys.numel() == 0:
                seen.append(torch.zeros_like(m, dtype=torch.bool))
                birth.append(torch.zeros_like(m))
                continue
            pos = torch.searchsorted(keys, m).clamp(max=keys.numel() - 1)
            seen.append(keys[pos] == m)
            birth.append(births[pos])
        return torch.stack(seen), torch.stack(birth)

    def record(self, morph: Tensor, birth: Tensor) -> MorphologyTable:
        """Add shapes, keeping each shape's earliest birth.

        Args:
            morph: [T, C] int64 morphology ids.
            birth: [T, C] int64 birth generations.
        """
        keys, births = [], []
        for k0, b0, m, b in zip(self.keys, self.births, morph, birth, strict=True):
            k = torch.cat([k0, m])
            bb = torch.cat([b0, b])
            # Sort by (key, birth) so that the first of each run of equal keys is earliest.
            order = torch.argsort(bb, stable=True)
            order = order[torch.argsort(k[order], stable=True)]
            k, bb = k[order], bb[order]
            first = torch.ones_like(k, dtype=torch.bool)
            first[1:] = k[1:] != k[:-1]
            keys.append(k[first])
            births.append(bb[first])
        return MorphologyTable(keys=tuple(keys), births=tuple(births))

    def state_dict(self) -> dict[str, Tensor]:
        counts = torch.tensor([k.numel() for k in self.keys], dtype=torch.int64)
        return {"counts": counts, "keys": torch.cat(self.keys).cpu(),
                "births": torch.cat(self.births).cpu()}

    @staticmethod
    def from_state_dict(
        d: dict[str, Tensor], device: torch.device | str = "cpu"
    ) -> MorphologyTable:
        counts = [int(c) for c in d["counts"]]
        keys = torch.split(d["keys"].to(device), counts)
        births = torch.split(d["births"].to(device), counts)
        return MorphologyTable(keys=tuple(k.clone() for k in keys),
                               births=tuple(b.clone() for b in births))


def child_births(
    *,
    protection: str,
    generation: int,
    parent_birth: Tensor,
    kind: Tensor,
    voxels_changed: Tensor,
    morph: Tensor,
    table: MorphologyTable,
    min_changed: float,
) -> Tensor:
    """Birth generations of the children made at ``generation``.

    Args:
        protection: 'none', 'morph' or 'control'.
        generation: the generation g that makes these children.
        parent_birth: [T, C] int64, the parents' birth generations.
        kind: [T, C] int64, KIND_BODY or KIND_CONTROL.
        voxels_changed: [T, C] int64, labels that differ from the parent's.
        morph: [T, C] int64 morphology ids of the children.
        table: the shapes seen in each trial before this generation's children.
        min_changed: threshold * R**3, the voxel changes a body mutation needs.

    Returns:
        [T, C] int64 birth generations.
    """
    if protection not in PROTECTIONS:
        raise ValueError(f"protection: must be one of {list(PROTECTIONS)}, got {protection!r}")
    birth = parent_birth.clone()
    now = torch.full_like(birth, generation)
    if protection == "control":
        return torch.where(kind == KIND_CONTROL, now, birth)
    if protection == "none":
        return birth
    body = kind == KIND_BODY
    seen, seen_birth = table.lookup(morph)
    # Two children of one generation may share a new shape; the first one makes it "seen"
    # for neither, so both count as new (they are born in the same generation anyway).
    enough = voxels_changed.to(torch.float64) >= min_changed
    birth = torch.where(body & ~seen & enough, now, birth)
    # The larger age is the earlier birth.
    return torch.where(body & seen, torch.minimum(birth, seen_birth), birth)
