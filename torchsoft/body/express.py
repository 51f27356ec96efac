"""Express genomes as robots the physics can run (the paper's robot encoding).

Both networks of every individual are evaluated over the R^3 grid in one batched
pass each (`torchsoft.genome.cppn.evaluate`); the output fields become material,
phase and frequency by `torchsoft.body.morphology`, or, for the closed-loop controller
(GenomeConfig.controller 'neural'), the synapse matrix by `torchsoft.control.neural`.
"""

from __future__ import annotations

import torch

from torchsoft.body.morphology import (
    frequency_from_outputs,
    material_from_outputs,
    phase_from_outputs,
)
from torchsoft.control.neural import FREQUENCY, synapses_from_outputs
from torchsoft.genome.config import N_CONTROL_OUTPUTS, GenomeConfig
from torchsoft.genome.cppn import evaluate, grid_inputs
from torchsoft.genome.genomes import Genomes
from torchsoft.physics.robots import Robots
from torchsoft.threads import single_threaded
from torchsoft.types import Tensor


@single_threaded
def develop(genomes: Genomes, resolution: int, cfg: GenomeConfig) -> tuple[Tensor, Tensor, Tensor]:
    """Phenotypes of N genomes on an R^3 grid.

    Returns:
        material: [N, R, R, R] int64, largest component only.
        phase: [N, R, R, R] float32, cycles in (-1, 1).
        frequency: [N] float32, Hz in [base - gain/2, base + gain/2].
    """
    inputs = grid_inputs(resolution, genomes.device)
    body = evaluate(genomes.body, inputs, cfg.n_body_outputs)
    control = evaluate(genomes.control, inputs, N_CONTROL_OUTPUTS)
    return (
        material_from_outputs(body, resolution),
        phase_from_outputs(control, resolution),
        frequency_from_outputs(control, cfg.frequency_base, cfg.frequency_gain),
    )


@single_threaded
def develop_neural(genomes: Genomes, resolution: int, cfg: GenomeConfig
                   ) -> tuple[Tensor, Tensor]:
    """Phenotypes of N genomes with the closed-loop controller on an R^3 grid.

    Returns:
        material: [N, R, R, R] int64, largest component only.
        synapses: [N, R, R, R, 16] float32 in {-1, 0, +1} (every cell, as the authors').
    """
    inputs = grid_inputs(resolution, genomes.device)
    body = evaluate(genomes.body, inputs, cfg.n_body_outputs)
    control = evaluate(genomes.control, inputs, cfg.n_control_outputs)
    return material_from_outputs(body, resolution), synapses_from_outputs(control, resolution)


@single_threaded
def express(genomes: Genomes, resolution: int, cfg: GenomeConfig) -> Robots:
    """N genomes -> `ts.Robots` with material [N, R, R, R], phase and frequency [N]
    (controller 'neural': synapses [N, R, R, R, 16], phase 0 and frequency 10 Hz)."""
    if cfg.controller == "neural":
        material, synapses = develop_neural(genomes, resolution, cfg)
        n = material.shape[0]
        return Robots(material=material, phase=torch.zeros(material.shape, dtype=torch.float32,
                                                           device=material.device),
                      frequency=torch.full((n,), FREQUENCY, dtype=torch.float32,
                                           device=material.device),
                      synapses=synapses)
    material, phase, frequency = develop(genomes, resolution, cfg)
    return Robots(material=material, phase=phase, frequency=frequency)
