"""Static settings of the CPPN genomes and their mutation.

Defaults follow the authors' published code (Cheney et al. 2018, "Scalable
co-optimization of morphology and control in embodied machines", J. R. Soc.
Interface 15: 20170937): the initial network gets 5 add-node, 10 add-link, 100
weight, 5 remove-link and 100 function mutations; weights are perturbed by
N(0, 0.5^2) and clipped to [-1, 1]; added links start at +-0.1; the six operators
are equally likely; a child mutates its body network with probability 0.5.
"""

from __future__ import annotations

import dataclasses
import math

N_INPUTS = 5  # x, y, z, d, bias (Cheney et al. 2018's robot encoding)
N_CONTROL_OUTPUTS = 2  # phase, frequency (controller 'phase')
CONTROL_OUTPUTS = {"phase": N_CONTROL_OUTPUTS, "neural": 32}  # neural: 16 weights, 16 presences
NEW_NODE_FUNCTIONS = ("sigmoid", "random")


def _int_at_least(name: str, value: object, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}: must be an integer >= {low}, got {value!r}")


def _unit(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: must be a number in [0, 1], got {value!r}")


def _positive(name: str, value: object) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")


@dataclasses.dataclass(frozen=True, slots=True)
class GenomeConfig:
    """Capacities, initial-network recipe and mutation settings.

    Invalid values raise ValueError naming the field and its allowed range.

    Attributes:
        node_capacity: C, node slots per network (5 inputs + outputs + hidden).
            An add-node that finds no free slot is a no-op, so the try is retried.
        edge_capacity: E, link slots per network; edits that would overflow are no-ops.
        max_retries: tries per child until the phenotype changes (orig: 10000; the
            child is a copy of its parent, with success False, if all fail).
        max_init_draws: redraws of a non-viable initial body before giving up.
        hard_output: give the body network a third output that selects hard material.
        init_add_node, init_add_link, init_weight, init_remove_link, init_function:
            how many of each mutation build an initial network, in this order.
        weight_sigma: standard deviation of a weight perturbation.
        weight_bound: weights are clipped to [-weight_bound, weight_bound].
        add_link_weight: magnitude of a new link's weight (random sign).
        new_node_function: 'sigmoid' (orig) or 'random' for a node made by add-node.
        body_probability: probability that a child mutates its body network.
        operator_weights: relative odds of (remove node, remove link, add node,
            add link, mutate weight, mutate function).
        min_filled, min_muscle: viability, as fractions of the grid's cells.
        min_voxels_changed: voxel labels a body mutation must change.
        frequency_base, frequency_gain: f = base + gain * clip(mean, -0.5, 0.5) Hz.
        controller: 'phase' (the controller network paints phase offsets and a frequency)
            or 'neural' (it paints every voxel's synapse matrix, 32 outputs;
            torchsoft.control.neural; the frequency is then fixed at 10 Hz).
    """

    node_capacity: int = 64
    edge_capacity: int = 256
    max_retries: int = 1000
    max_init_draws: int = 1000
    hard_output: bool = False
    init_add_node: int = 5
    init_add_link: int = 10
    init_weight: int = 100
    init_remove_link: int = 5
    init_function: int = 100
    weight_sigma: float = 0.5
    weight_bound: float = 1.0
    add_link_weight: float = 0.1
    new_node_function: str = "sigmoid"
    body_probability: float = 0.5
    operator_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    min_filled: float = 0.10
    min_muscle: float = 0.05
    min_voxels_changed: int = 1
    frequency_base: float = 7.5
    frequency_gain: float = 5.0
    controller: str = "phase"

    def __post_init__(self) -> None:
        if self.controller not in CONTROL_OUTPUTS:
            raise ValueError(f"controller: must be one of {list(CONTROL_OUTPUTS)}, "
                             f"got {self.controller!r}")
        if not isinstance(self.hard_output, bool):
            raise ValueError(f"hard_output: must be True or False, got {self.hard_output!r}")
        outputs = max(self.n_body_outputs, self.n_control_outputs)
        _int_at_least("node_capacity", self.node_capacity, N_INPUTS + outputs + 1)
        _int_at_least("edge_capacity", self.edge_capacity, N_INPUTS * outputs + 1)
        _int_at_least("max_retries", self.max_retries, 1)
        _int_at_least("max_init_draws", self.max_init_draws, 1)
        for name in ("init_add_node", "init_add_link", "init_weight", "init_remove_link",
                     "init_function"):
            _int_at_least(name, getattr(self, name), 0)
        _int_at_least("min_voxels_changed", self.min_voxels_changed, 1)
        _positive("weight_sigma", self.weight_sigma)
        _positive("weight_bound", self.weight_bound)
        _positive("frequency_gain", self.frequency_gain)
        _positive("frequency_base", self.frequency_base)
        if self.frequency_base - 0.5 * self.frequency_gain <= 0:
            raise ValueError(
                "frequency_base: must exceed frequency_gain/2 so that every frequency is > 0, "
                f"got base {self.frequency_base!r} and gain {self.frequency_gain!r}"
            )
        w = self.add_link_weight
        number = isinstance(w, (int, float)) and not isinstance(w, bool)
        if not number or not 0 <= w <= self.weight_bound:
            raise ValueError(f"add_link_weight: must be a number in [0, weight_bound], got {w!r}")
        if self.new_node_function not in NEW_NODE_FUNCTIONS:
            raise ValueError(
                f"new_node_function: must be one of {NEW_NODE_FUNCTIONS}, "
                f"got {self.new_node_function!r}"
            )
        for name in ("body_probability", "min_filled", "min_muscle"):
            _unit(name, getattr(self, name))
        ow = self.operator_weights
        if (
            not isinstance(ow, (tuple, list))
            or len(ow) != 6
            or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in ow)
            or sum(ow) <= 0
        ):
            raise ValueError(
                "operator_weights: must be 6 finite numbers >= 0 with a positive sum, "
                f"got {ow!r}"
            )
        object.__setattr__(self, "operator_weights", tuple(float(x) for x in ow))

    @property
    def n_body_outputs(self) -> int:
        """presence, muscle (and hard when hard_output)."""
        return 3 if self.hard_output else 2

    @property
    def n_control_outputs(self) -> int:
        """phase, frequency (2) for 'phase'; 16 weights and 16 presences for 'neural'."""
        return CONTROL_OUTPUTS[self.controller]

    @property
    def n_init_ops(self) -> int:
        return (self.init_add_node + self.init_add_link + self.init_weight
                + self.init_remove_link + self.init_function)
