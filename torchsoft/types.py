"""Shape letters used in shape comments and docstrings across torchsoft.

One legend, kept here so that every `# [B, X, Y, Z]` comment means the same thing:

    B  robots in a physics batch (all trials, all children)
    T  independent trials (seeds) sharing one tensor batch
    P  population size (parents) of one trial
    X, Y, Z  the voxel grid; a robot occupies X*Y*Z cells (R*R*R in evolution)
    NX, NY, NZ  the corner-node grid, X+1, Y+1, Z+1
    S  springs, D spring directions (13 in the corner lattice)
    F  recorded frames of a trace
    C  CPPN node capacity, E  CPPN edge capacity
"""

from __future__ import annotations

import torch

Tensor = torch.Tensor

# Material codes of a voxel cell (the physics, docs/physics.md).
EMPTY = 0
PASSIVE = 1
MUSCLE = 2
HARD = 3
MATERIAL_CODES = (EMPTY, PASSIVE, MUSCLE, HARD)
MATERIAL_NAMES = {EMPTY: "empty", PASSIVE: "passive", MUSCLE: "muscle", HARD: "hard"}
