"""Controllers: the parameters each controller kind gives a robot, and how they are made.

- phase (the default): a per-voxel phase offset on one global sine (torchsoft.body);
- neural: a recurrent network in every voxel with touch and neighbour inputs
  (:mod:`torchsoft.control.neural`), driven by a synapse matrix [B, X, Y, Z, 16].

The physics receives a controller's parameters (phases, or synapses), never a CPPN.
"""

from torchsoft.control.neural import (
    FREQUENCY,
    N_OUTPUTS,
    N_SYNAPSES,
    network_step,
    synapses_from_outputs,
    tanh_exact,
)

CONTROLLERS = ("phase", "neural")

__all__ = ["CONTROLLERS", "FREQUENCY", "N_OUTPUTS", "N_SYNAPSES", "network_step",
           "synapses_from_outputs", "tanh_exact"]
