"""Ages for age-fitness selection, with morphological or controller protection.

Ages are stored as *birth generations*: an individual's age at generation g is
``g - birth``. Every individual then ages by one each generation for free, and a child
inherits its parent's age by inheriting its parent's birth (docs/design.md, after
Cheney et al. 2018, "Scalable co-optimization of morphology and control in embodied
machines").

Protection rules for a child made at generation g (its inherited age is its parent's
age at g):

* ``morph``: a body child whose voxel labels differ from its parent's in at least
  ``threshold * R**3`` cells *and* whose shape is not in its trial's shape table is
  reborn (age 0). A body child whose shape *is* in the table takes the larger of its
  inherited age and the table's entry for that shape.
* ``control``: a controller child is reborn. With the closed-loop controller
  (controller 'neural') only when it changed more than ``min_control_changed``
  synapse-matrix entries, the authors' minControlDiffForAgeReset 0.05 of the grid's
  R**3 * 16 entries (cppn/mainSoftbotTwoNetworks_neuralNet.py; :func:`min_synapses_changed`).
* ``none``: children inherit; selection ignores age.

**The shape table** (the authors' code writes it at every evaluation). Per trial it maps
a shape (morphology id) to the *age* of the latest evaluated individual of that shape,
taken at its evaluation, after its own rule above was applied. The initial population
(age 0) and every child, body or controller, viable or not, write; the latest write
overwrites; an entry is a frozen number, so an extinct shape's entry does not keep
ageing. The table is kept under every protection; only ``morph`` reads it.

**Order inside a generation.** The original evaluates a generation's children one after
another, so a child sees the entries written by the children before it. Here the P
children of a generation are taken in child index order (0..P-1): child j sees the table
of the earlier generations updated by children 0..j-1 of its own generation, and the
table after the generation holds, for each shape, the age of its last child. Two
same-shape body children of one generation are therefore not both "new": the first may
be reborn, the second then finds the shape recorded and takes max(inherited, entry).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import torch

from torchsoft.types import Tensor
from torchsoft.variation import KIND_BODY, KIND_CONTROL

PROTECTIONS = ("none", "morph", "control")
MIN_CONTROL_DIFF = 0.05  # the authors' minControlDiffForAgeReset (controller 'neural')


def min_synapses_changed(resolution: int, synapses: int = 16) -> float:
    """The synapse entries a controller child must change, strictly more than, to be
    reborn under controller protection: 0.05 * R**3 * 16."""
    return MIN_CONTROL_DIFF * resolution**3 * synapses


@dataclasses.dataclass(frozen=True)
class MorphologyTable:
    """The shape table of each trial: shape -> age of its latest evaluated individual.

    Attributes:
        keys: per trial, [K_t] int64 sorted morphology ids.
        ages: per trial, [K_t] int64 the age written by the latest evaluation of each shape.
    """

    keys: tuple[Tensor, ...]
    ages: tuple[Tensor, ...]

    @staticmethod
    def empty(trials: int, device: torch.device | str = "cpu") -> MorphologyTable:
        z = torch.zeros(0, dtype=torch.int64, device=device)
        return MorphologyTable(keys=(z,) * trials, ages=(z,) * trials)

    def lookup(self, morph: Tensor) -> tuple[Tensor, Tensor]:
        """Which shapes are recorded, and their entries.

        Args:
            morph: [T, C] int64 morphology ids.

        Returns:
            seen [T, C] bool, age [T, C] int64 (meaningful where seen).
        """
        seen, age = [], []
        for keys, ages, m in zip(self.keys, self.ages, morph, strict=True):
            if keys.numel() == 0:
                seen.append(torch.zeros_like(m, dtype=torch.bool))
                age.append(torch.zeros_like(m))
                continue
            pos = torch.searchsorted(keys, m).clamp(max=keys.numel() - 1)
            seen.append(keys[pos] == m)
            age.append(ages[pos])
        return torch.stack(seen), torch.stack(age)

    def record(self, morph: Tensor, age: Tensor) -> MorphologyTable:
        """Write evaluations in order: the old entries, then columns 0..C-1; the last
        write of a shape wins.

        Args:
            morph: [T, C] int64 morphology ids.
            age: [T, C] int64 ages at evaluation.
        """
        keys, ages = [], []
        for k0, a0, m, a in zip(self.keys, self.ages, morph, age, strict=True):
            k = torch.cat([k0, m])
            aa = torch.cat([a0, a])
            order = torch.argsort(k, stable=True)  # equal keys stay in write order
            k, aa = k[order], aa[order]
            last = torch.ones_like(k, dtype=torch.bool)
            last[:-1] = k[1:] != k[:-1]
            keys.append(k[last])
            ages.append(aa[last])
        return MorphologyTable(keys=tuple(keys), ages=tuple(ages))

    def state_dict(self) -> dict[str, Tensor]:
        counts = torch.tensor([k.numel() for k in self.keys], dtype=torch.int64)
        return {"counts": counts, "keys": torch.cat(self.keys).cpu(),
                "ages": torch.cat(self.ages).cpu()}

    @staticmethod
    def from_state_dict(
        d: dict[str, Tensor], device: torch.device | str = "cpu"
    ) -> MorphologyTable:
        if "ages" not in d:
            raise ValueError("checkpoint: its shape table holds birth generations (the old "
                             "earliest-birth rule), not ages; start the run over")
        counts = [int(c) for c in d["counts"]]
        keys = torch.split(d["keys"].to(device), counts)
        ages = torch.split(d["ages"].to(device), counts)
        return MorphologyTable(keys=tuple(k.clone() for k in keys),
                               ages=tuple(a.clone() for a in ages))


def protection_codes(protection: str | Sequence[str], trials: int) -> Tensor:
    """[T] int64 index into PROTECTIONS of each trial's protection.

    Args:
        protection: one name for every trial, or one per trial.
        trials: T.
    """
    names = [protection] * trials if isinstance(protection, str) else list(protection)
    if len(names) != trials:
        raise ValueError(f"protection: {len(names)} protections for {trials} trials")
    for name in names:
        if name not in PROTECTIONS:
            raise ValueError(f"protection: must be one of {list(PROTECTIONS)}, got {name!r}")
    return torch.tensor([PROTECTIONS.index(n) for n in names], dtype=torch.int64)


def _previous_same_shape(morph: Tensor) -> Tensor:
    """[T, C] index of the latest earlier child with the same shape, -1 if none."""
    c = morph.shape[1]
    same = morph[:, :, None] == morph[:, None, :]  # [T, j, i]
    earlier = torch.ones(c, c, dtype=torch.bool, device=morph.device).tril(-1)  # i < j
    index = torch.arange(1, c + 1, device=morph.device)
    return (torch.where(same & earlier, index, 0)).amax(dim=2) - 1


def child_births(
    *,
    protection: str | Sequence[str],
    generation: int,
    parent_birth: Tensor,
    kind: Tensor,
    voxels_changed: Tensor,
    morph: Tensor,
    table: MorphologyTable,
    min_changed: float | Tensor,
    synapses_changed: Tensor | None = None,
    min_synapses: float | None = None,
) -> tuple[Tensor, MorphologyTable]:
    """Birth generations of the children made at ``generation``, and the table they leave.

    Args:
        protection: 'none', 'morph' or 'control', for every trial or one per trial.
        generation: the generation g that makes these children.
        parent_birth: [T, C] int64, the parents' birth generations.
        kind: [T, C] int64, KIND_BODY or KIND_CONTROL.
        voxels_changed: [T, C] int64, labels that differ from the parent's.
        morph: [T, C] int64 morphology ids of the children.
        table: each trial's shape table before this generation's children.
        min_changed: threshold * R**3, the voxel changes a body mutation needs; a number,
            or [T] per trial.
        synapses_changed: [T, C] int64 synapse entries changed from the parent, and
        min_synapses: the count a controller child must exceed to be reborn under
            ``control`` (controller 'neural'); None: every controller child is reborn.

    Returns:
        [T, C] int64 birth generations, and ``table`` with the children's ages written in
        child index order.
    """
    t = parent_birth.shape[0]
    code = protection_codes(protection, t).to(parent_birth.device)[:, None]  # [T, 1]
    inherited = generation - parent_birth  # [T, C] ages
    zero = torch.zeros_like(inherited)
    reborn = (code == PROTECTIONS.index("control")) & (kind == KIND_CONTROL)
    if min_synapses is not None:
        reborn = reborn & (synapses_changed.to(torch.float64) > min_synapses)
    age = torch.where(reborn, zero, inherited)
    body_morph = (code == PROTECTIONS.index("morph")) & (kind == KIND_BODY)  # [T, C]
    threshold = torch.as_tensor(min_changed, dtype=torch.float64, device=age.device)
    enough = voxels_changed.to(torch.float64) >= threshold.reshape(-1, 1)
    seen, entry = table.lookup(morph)

    def morph_rule(seen: Tensor, entry: Tensor, inherited: Tensor, enough: Tensor) -> Tensor:
        return torch.where(seen, torch.maximum(inherited, entry),
                           torch.where(enough, torch.zeros_like(inherited), inherited))

    age = torch.where(body_morph, morph_rule(seen, entry, inherited, enough), age)
    # Children whose shape an earlier child of this generation wrote: in index order,
    # that child's age is the entry they see.
    prev = _previous_same_shape(morph)  # [T, C]
    for j in torch.nonzero((prev >= 0).any(dim=0)).flatten().tolist():
        has = prev[:, j] >= 0
        earlier = torch.gather(age, 1, prev[:, j:j + 1].clamp(min=0))[:, 0]
        ruled = morph_rule(has | seen[:, j], torch.where(has, earlier, entry[:, j]),
                           inherited[:, j], enough[:, j])
        age[:, j] = torch.where(body_morph[:, j], ruled, age[:, j])
    return generation - age, table.record(morph, age)
