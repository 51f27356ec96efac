"""What both physics models share below them: each robot's evaluation schedule in its own
steps, and each voxel's actuation fields (the size factor of the paper's open-loop
controller). physics/model.py, the table of models, and the models themselves import
this; it imports neither.
"""

from __future__ import annotations

import math

import torch

from torchsoft.physics.config import SimConfig
from torchsoft.physics.robots import Robots
from torchsoft.types import MUSCLE, Tensor


def evaluation_schedule(cfg: SimConfig, frequency: Tensor, dt: Tensor,
                        exists: Tensor) -> tuple[Tensor, Tensor]:
    """Each robot's settle end and evaluation end, in its own steps: ([B], [B]) long.

    The evaluation lasts settle_time + cycles / f; a robot without voxels has no steps.
    Both models count steps this way, so a robot's duration does not depend on the model
    beyond its dt.
    """
    duration = cfg.settle_time + cfg.cycles / frequency.double()
    end_steps = torch.ceil(duration / dt.double() - 1e-9).long()
    settle_steps = torch.round(cfg.settle_time / dt.double()).long()
    return settle_steps, torch.where(exists, end_steps, 0)


def actuation_fields(robots: Robots, cfg: SimConfig) -> tuple[Tensor, Tensor, Tensor]:
    """Each voxel's muscle amplitude and the sin and cos of its 2 pi phase, [X, Y, Z, B]
    each in cfg's dtype and device (0 for every voxel that is not muscle): the paper's
    size factor is s = 1 + amplitude (sin_phase cos 2 pi f t + cos_phase sin 2 pi f t)."""
    dev, dt_ = cfg.torch_device, cfg.torch_dtype
    muscle = (robots.material.to(dev).permute(1, 2, 3, 0) == MUSCLE).to(dt_)
    angle = (2 * math.pi) * robots.phase.to(dev, torch.float64).permute(1, 2, 3, 0)
    return (cfg.amplitude * muscle, torch.sin(angle).to(dt_) * muscle,
            torch.cos(angle).to(dt_) * muscle)
