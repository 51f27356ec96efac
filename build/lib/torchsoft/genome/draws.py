"""Random draws, trial by trial: each trial's numbers and initial networks.

After the authors' code (Cheney et al. 2018), an initial network links every input
to every output with weight 0, then gets 5 add-node, 10 add-link, 100 weight,
5 remove-link and 100 function mutations (the cfg.init_* counts, in that order).

Randomness: trial t owns rows t*per_trial .. (t+1)*per_trial - 1 and draws only from
generators[t], in an order that depends only on its own rows, so a trial's networks
are bit-identical whatever other trials share the batch. Numbers are drawn as float64
tensors on the generator's device and handed to the host-side `operators` as lists.
"""

from __future__ import annotations

import torch

from torchsoft.genome.config import GenomeConfig
from torchsoft.genome.operators import (
    ADD_LINK,
    ADD_NODE,
    MUTATE_FUNCTION,
    MUTATE_WEIGHT,
    N_NORMALS,
    N_UNIFORMS,
    OPERATORS,
    REMOVE_LINK,
    HostNet,
    prune,
)


def check_batch(n: int | None, generators: list[torch.Generator], per_trial: int,
                resolution: int) -> None:
    """Raise ValueError unless N rows (when given) are len(generators) trials of per_trial."""
    if not generators or not all(isinstance(g, torch.Generator) for g in generators):
        raise ValueError("generators: expected a non-empty list of torch.Generator, one per trial")
    if isinstance(per_trial, bool) or not isinstance(per_trial, int) or per_trial < 1:
        raise ValueError(f"per_trial: must be an integer >= 1, got {per_trial!r}")
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 2:
        raise ValueError(f"resolution: must be an integer >= 2, got {resolution!r}")
    if n is not None and n != len(generators) * per_trial:
        raise ValueError(f"parents: expected len(generators) * per_trial = "
                         f"{len(generators) * per_trial} rows (trial-major), got {n}")


def draw_uniform(g: torch.Generator, shape: tuple[int, ...]) -> list:
    """Nested lists of `shape` numbers in [0, 1) from g."""
    return torch.rand(shape, generator=g, dtype=torch.float64, device=g.device).tolist()


def draw_normal(g: torch.Generator, shape: tuple[int, ...]) -> list:
    """Nested lists of `shape` standard normal numbers from g."""
    return torch.randn(shape, generator=g, dtype=torch.float64, device=g.device).tolist()


def _init_recipe(cfg: GenomeConfig) -> list[int]:
    return ([ADD_NODE] * cfg.init_add_node + [ADD_LINK] * cfg.init_add_link
            + [MUTATE_WEIGHT] * cfg.init_weight + [REMOVE_LINK] * cfg.init_remove_link
            + [MUTATE_FUNCTION] * cfg.init_function)


def random_network(uniforms: list, normals: list, n_outputs: int, cfg: GenomeConfig) -> HostNet:
    """An initial network from the minimal one, by the recipe of cfg.init_* counts.

    Args:
        uniforms: [cfg.n_init_ops][N_UNIFORMS] numbers in [0, 1).
        normals: [cfg.init_weight][N_NORMALS] standard normal numbers.
    """
    net = HostNet.minimal(cfg.node_capacity, cfg.edge_capacity, n_outputs)
    k_weight = 0
    for op, u in zip(_init_recipe(cfg), uniforms, strict=True):
        z: list[float] = []
        if op == MUTATE_WEIGHT:
            z = normals[k_weight]
            k_weight += 1
        OPERATORS[op](net, u[1], u[2], z, cfg)
    prune(net)
    return net


def draw_networks(rows: list[int], per_trial: int, generators: list[torch.Generator],
                  n_outputs: int, cfg: GenomeConfig) -> dict[int, HostNet]:
    """New random networks for `rows` (ascending), each trial drawing from its own stream."""
    out: dict[int, HostNet] = {}
    for t, g in enumerate(generators):
        mine = [i for i in rows if i // per_trial == t]
        if not mine:
            continue
        us = draw_uniform(g, (len(mine), cfg.n_init_ops, N_UNIFORMS))
        zs = draw_normal(g, (len(mine), cfg.init_weight, N_NORMALS))
        for i, u, z in zip(mine, us, zs, strict=True):
            out[i] = random_network(u, z, n_outputs, cfg)
    return out
