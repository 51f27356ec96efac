"""torchsoft: co-evolve voxel soft-robot bodies and brains as one PyTorch tensor program.

The public surface (the README's "The physics" and docs/design.md)::

    import torchsoft as ts
    robots = ts.Robots(material=M, phase=P, frequency=F, fixed=None)
    res = ts.simulate(robots, ts.SimConfig())

Importing torchsoft before torch makes torch's OpenMP workers sleep rather than spin
between parallel regions (``OMP_WAIT_POLICY=PASSIVE``, see ``torchsoft.openmp``).
"""

import torchsoft.openmp  # noqa: F401  (first: it must run before torch is imported)
from torchsoft.physics.config import SimConfig
from torchsoft.physics.robot_file import load_robots, load_robots_with_metadata, save_robots
from torchsoft.physics.robots import Robots
from torchsoft.physics.simulate import SimResult, Trace, simulate
from torchsoft.physics.vxa import save_vxa

__all__ = [
    "Robots",
    "SimConfig",
    "SimResult",
    "Trace",
    "load_robots",
    "load_robots_with_metadata",
    "save_robots",
    "save_vxa",
    "simulate",
]
