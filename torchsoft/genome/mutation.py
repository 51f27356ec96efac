"""Initial networks, mutation with phenotype-change retries (SPEC section 2).

After the authors' code (Cheney et al. 2018):
- An initial network links every input to every output with weight 0, then gets
  5 add-node, 10 add-link, 100 weight, 5 remove-link and 100 function mutations.
  An initial body is redrawn until it is viable; the controller is drawn once.
- A child mutates exactly one of its parent's networks: the body with probability
  0.5, otherwise the controller (paper). One of the six operators, each with odds
  1/6, edits a fresh copy of that network; dangling nodes are pruned.
- The edit is retried, each time from a fresh copy with a newly drawn operator,
  until the phenotype changes: a body edit must change >= 1 voxel label (after the
  largest component is kept) and stay viable; a controller edit must change the
  phase of some muscle voxel, or the frequency (controller 'neural': the synapse matrix
  of some voxel, passive or muscle). After cfg.max_retries failed tries
  (orig: 10000) the child is an unchanged copy of its parent and its report says
  success False.

Batching: all children try at once, in rounds; in round r every pending child makes
min(2^r, 64) tries, all evaluated in one batched pass, and keeps its earliest
successful try, so `tries` counts exactly as a one-at-a-time loop would. Graph
edits are host-side Python (`operators`). Randomness: trial t (rows t*per_trial ..
(t+1)*per_trial - 1) draws only from generators[t], in a fixed order that depends
only on its own rows, so a trial's genomes are bit-identical whatever other trials
share the batch.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from torchsoft.body.morphology import frequency_from_outputs, material_from_outputs
from torchsoft.body.viability import is_viable
from torchsoft.control.neural import synapses_from_outputs
from torchsoft.genome.config import N_CONTROL_OUTPUTS, GenomeConfig
from torchsoft.genome.cppn import CPPN, EMPTY_SLOT, evaluate, grid_inputs
from torchsoft.genome.genomes import Genomes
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
    choose_operator,
    prune,
)
from torchsoft.threads import single_threaded
from torchsoft.types import MUSCLE, Tensor

KIND_INIT, KIND_BODY, KIND_CONTROL = 0, 1, 2
_MAX_TRIES_PER_ROUND = 64  # tries of one child evaluated in one batched pass


@dataclasses.dataclass(frozen=True, slots=True)
class MutationReport:
    """What made each child.

    Attributes:
        kind: [N] int64, 0 init, 1 body mutation, 2 controller mutation.
        voxels_changed: [N] int64, voxel labels that differ from the parent's
            (0 for controller mutations and failures).
        success: [N] bool, False when every try failed; the child is then an
            unchanged copy of its parent.
        tries: [N] int64, edits tried, the accepted one included.
        operator: [N] int64, the accepted operator (index into
            operators.OPERATOR_NAMES), -1 for failures and initial genomes.
        synapses_changed: [N] int64, synapse-matrix entries (over every cell of the grid,
            as the authors' controlDiff) that differ from the parent's; 0 for body
            mutations, failures and the phase controller.
    """

    kind: Tensor
    voxels_changed: Tensor
    success: Tensor
    tries: Tensor
    operator: Tensor
    synapses_changed: Tensor | None = None

    def __post_init__(self) -> None:
        if self.synapses_changed is None:
            object.__setattr__(self, "synapses_changed", torch.zeros_like(self.kind))

    @staticmethod
    def initial(n: int, device: torch.device | str = "cpu") -> MutationReport:
        """The report of N initial genomes: kind 0, nothing changed."""
        zeros = torch.zeros(n, dtype=torch.long, device=device)
        return MutationReport(kind=zeros, voxels_changed=zeros.clone(),
                              success=torch.ones(n, dtype=torch.bool, device=device),
                              tries=zeros.clone(), operator=torch.full_like(zeros, -1))

    def __len__(self) -> int:
        return self.kind.shape[0]


class _Rows:
    """Host copies of N networks as numpy arrays, read and written row by row."""

    __slots__ = ("func", "src", "dst", "weight", "mask", "n_outputs")

    def __init__(self, func, src, dst, weight, mask, n_outputs: int) -> None:
        self.func, self.src, self.dst, self.weight, self.mask = func, src, dst, weight, mask
        self.n_outputs = n_outputs

    @staticmethod
    def empty(n: int, cfg: GenomeConfig, n_outputs: int) -> _Rows:
        c, e = cfg.node_capacity, cfg.edge_capacity
        return _Rows(np.full((n, c), EMPTY_SLOT, np.int64), np.zeros((n, e), np.int64),
                     np.zeros((n, e), np.int64), np.zeros((n, e), np.float32),
                     np.zeros((n, e), bool), n_outputs)

    @staticmethod
    def from_cppn(net: CPPN, n_outputs: int) -> _Rows:
        return _Rows(*(getattr(net, f.name).cpu().numpy().copy()
                       for f in dataclasses.fields(CPPN)), n_outputs)

    def get(self, i: int) -> HostNet:
        k = np.flatnonzero(self.mask[i])
        edges = list(zip(self.src[i, k].tolist(), self.dst[i, k].tolist(),
                         self.weight[i, k].tolist(), strict=True))
        return HostNet(self.func[i].tolist(), edges, self.n_outputs, self.mask.shape[1])

    def put(self, i: int, net: HostNet) -> None:
        m = len(net.edges)
        self.func[i] = net.func
        self.src[i], self.dst[i], self.weight[i], self.mask[i] = 0, 0, 0.0, False
        if m:
            s, d, w = zip(*net.edges, strict=True)
            self.src[i, :m], self.dst[i, :m], self.weight[i, :m] = s, d, w
            self.mask[i, :m] = True

    @staticmethod
    def from_nets(nets: list[HostNet], cfg: GenomeConfig, n_outputs: int) -> _Rows:
        """Pack networks in one go (vectorised; `put` row by row is slower)."""
        rows = _Rows.empty(len(nets), cfg, n_outputs)
        if not nets:
            return rows
        rows.func[:] = [net.func for net in nets]
        counts = np.array([len(net.edges) for net in nets])
        flat = [e for net in nets for e in net.edges]
        if flat:
            links = np.array(flat, dtype=np.float64)  # [M, 3]; slots are small exact ints
            r = np.repeat(np.arange(len(nets)), counts)
            col = np.arange(len(flat)) - np.repeat(np.cumsum(counts) - counts, counts)
            rows.src[r, col] = links[:, 0].astype(np.int64)
            rows.dst[r, col] = links[:, 1].astype(np.int64)
            rows.weight[r, col] = links[:, 2].astype(np.float32)
            rows.mask[r, col] = True
        return rows

    def to_cppn(self, device: torch.device | str) -> CPPN:
        return CPPN(*(torch.from_numpy(a.copy()).to(device)
                      for a in (self.func, self.src, self.dst, self.weight, self.mask)))


def _check_batch(n: int | None, generators: list[torch.Generator], per_trial: int,
                 resolution: int) -> None:
    if not generators or not all(isinstance(g, torch.Generator) for g in generators):
        raise ValueError("generators: expected a non-empty list of torch.Generator, one per trial")
    if isinstance(per_trial, bool) or not isinstance(per_trial, int) or per_trial < 1:
        raise ValueError(f"per_trial: must be an integer >= 1, got {per_trial!r}")
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 2:
        raise ValueError(f"resolution: must be an integer >= 2, got {resolution!r}")
    if n is not None and n != len(generators) * per_trial:
        raise ValueError(f"parents: expected len(generators) * per_trial = "
                         f"{len(generators) * per_trial} rows (trial-major), got {n}")


def _uniform(g: torch.Generator, shape: tuple[int, ...]) -> list:
    return torch.rand(shape, generator=g, dtype=torch.float64, device=g.device).tolist()


def _normal(g: torch.Generator, shape: tuple[int, ...]) -> list:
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


def _draw_networks(rows: list[int], per_trial: int, generators: list[torch.Generator],
                   n_outputs: int, cfg: GenomeConfig) -> dict[int, HostNet]:
    """New random networks for `rows` (ascending), each trial drawing from its own stream."""
    out: dict[int, HostNet] = {}
    for t, g in enumerate(generators):
        mine = [i for i in rows if i // per_trial == t]
        if not mine:
            continue
        us = _uniform(g, (len(mine), cfg.n_init_ops, N_UNIFORMS))
        zs = _normal(g, (len(mine), cfg.init_weight, N_NORMALS))
        for i, u, z in zip(mine, us, zs, strict=True):
            out[i] = random_network(u, z, n_outputs, cfg)
    return out


@single_threaded
def init_population(generators: list[torch.Generator], per_trial: int, resolution: int,
                    cfg: GenomeConfig, *, device: torch.device | str = "cpu") -> Genomes:
    """Initial genomes of len(generators) trials, per_trial individuals each, trial-major.

    Trial t draws only from generators[t]: first the bodies, then the controllers of
    its individuals, then redraws of its non-viable bodies, round by round.

    Returns:
        Genomes of N = len(generators) * per_trial individuals, every body viable at
        this resolution.
    """
    _check_batch(None, generators, per_trial, resolution)
    n = len(generators) * per_trial
    nbo = cfg.n_body_outputs
    body = _Rows.empty(n, cfg, nbo)
    control = _Rows.empty(n, cfg, cfg.n_control_outputs)
    inputs = grid_inputs(resolution, device)
    pending = list(range(n))
    for draw in range(cfg.max_init_draws):
        nets = _draw_networks(pending, per_trial, generators, nbo, cfg)
        if draw == 0:
            for i, net in _draw_networks(pending, per_trial, generators,
                                         cfg.n_control_outputs, cfg).items():
                control.put(i, net)
        cand = _Rows.from_nets([nets[i] for i in pending], cfg, nbo)
        out = evaluate(cand.to_cppn(device), inputs, nbo)
        material = material_from_outputs(out, resolution)
        ok = is_viable(material, min_filled=cfg.min_filled, min_muscle=cfg.min_muscle).tolist()
        for i, good in zip(pending, ok, strict=True):
            if good:
                body.put(i, nets[i])
        pending = [i for i, good in zip(pending, ok, strict=True) if not good]
        if not pending:
            return Genomes(body.to_cppn(device), control.to_cppn(device))
    raise RuntimeError(f"init_population: {len(pending)} bodies still not viable after "
                       f"max_init_draws={cfg.max_init_draws} draws")


def _body_phenotype(net: CPPN, inputs: Tensor, resolution: int, cfg: GenomeConfig) -> Tensor:
    return material_from_outputs(evaluate(net, inputs, cfg.n_body_outputs), resolution)


@single_threaded
def mutate(parents: Genomes, generators: list[torch.Generator], per_trial: int,
           resolution: int, cfg: GenomeConfig) -> tuple[Genomes, MutationReport]:
    """One mutant child per parent row, retried until its phenotype changes.

    Args:
        parents: N genomes, trial-major (row i belongs to trial i // per_trial).
        generators: one torch.Generator per trial.
        per_trial: rows per trial.
        resolution: R of the grid on which phenotypes are compared.
        cfg: genome settings.

    Returns:
        (children, report): N child genomes on the parents' device, and what made them.
    """
    n = len(parents)
    _check_batch(n, generators, per_trial, resolution)
    dev = parents.device
    inputs = grid_inputs(resolution, dev)
    nbo = cfg.n_body_outputs
    p_body = evaluate(parents.body, inputs, nbo)
    p_material = material_from_outputs(p_body, resolution).flatten(1)  # [N, G]
    neural = cfg.controller == "neural"
    p_control = evaluate(parents.control, inputs, cfg.n_control_outputs)  # [N, 2 | 32, G]
    if neural:
        p_synapses = synapses_from_outputs(p_control, resolution).flatten(1, 3)  # [N, G, 16]
        p_present = p_material > 0
    else:
        p_phase = p_control[:, 0]
        p_freq = frequency_from_outputs(p_control, cfg.frequency_base, cfg.frequency_gain)
        p_muscle = p_material == MUSCLE

    is_body: list[bool] = []
    for g in generators:  # which network each child mutates
        is_body += [u < cfg.body_probability for u in _uniform(g, (per_trial,))]
    rows = {True: _Rows.from_cppn(parents.body, nbo),
            False: _Rows.from_cppn(parents.control, cfg.n_control_outputs)}
    children = {True: _Rows.from_cppn(parents.body, nbo),
                False: _Rows.from_cppn(parents.control, cfg.n_control_outputs)}
    originals = [rows[is_body[i]].get(i) for i in range(n)]
    tries = [0] * n
    success = [False] * n
    changed = [0] * n
    synapses_changed = [0] * n
    operator = [-1] * n
    pending = list(range(n))
    spent = 0  # tries made by every still-pending child
    per_round = 1
    while pending and spent < cfg.max_retries:
        k = min(per_round, cfg.max_retries - spent)
        per_round = min(2 * per_round, _MAX_TRIES_PER_ROUND)
        # cand[kind]: (child, try number, edited network, operator)
        cand: dict[bool, list[tuple[int, int, HostNet, int]]] = {True: [], False: []}
        for t, g in enumerate(generators):
            mine = [i for i in pending if i // per_trial == t]
            if not mine:
                continue
            us = _uniform(g, (len(mine), k, N_UNIFORMS))
            zs = _normal(g, (len(mine), k, N_NORMALS))
            for i, ui, zi in zip(mine, us, zs, strict=True):
                for j, (u, z) in enumerate(zip(ui, zi, strict=True)):
                    net = originals[i].copy()
                    op = choose_operator(u[0], cfg)
                    if OPERATORS[op](net, u[1], u[2], z, cfg):
                        cand[is_body[i]].append((i, j, net, op))
        first: dict[int, tuple[int, HostNet, int, int, int]] = {}  # child -> earliest success
        for body_kind, items in cand.items():
            if not items:
                continue
            idx = torch.tensor([it[0] for it in items], dtype=torch.long, device=dev)
            nets = _Rows.from_nets([it[2] for it in items], cfg,
                                   rows[body_kind].n_outputs).to_cppn(dev)
            if body_kind:
                material = _body_phenotype(nets, inputs, resolution, cfg)
                diff = (material.flatten(1) != p_material[idx]).sum(1)
                viable = is_viable(material, min_filled=cfg.min_filled, min_muscle=cfg.min_muscle)
                ok = viable & (diff >= cfg.min_voxels_changed)
                entries = torch.zeros_like(idx)
            elif neural:
                out = evaluate(nets, inputs, cfg.n_control_outputs)
                new = synapses_from_outputs(out, resolution).flatten(1, 3) != p_synapses[idx]
                ok = (new & p_present[idx, :, None]).flatten(1).any(1)  # some voxel's
                entries = new.flatten(1).sum(1)  # [M], over every cell
                diff = torch.zeros_like(idx)
            else:
                out = evaluate(nets, inputs, N_CONTROL_OUTPUTS)
                freq = frequency_from_outputs(out, cfg.frequency_base, cfg.frequency_gain)
                moved = ((out[:, 0] != p_phase[idx]) & p_muscle[idx]).any(1)
                ok = moved | (freq != p_freq[idx])
                diff = torch.zeros_like(idx)
                entries = torch.zeros_like(idx)
            for (i, j, net, op), good, dv, de in zip(items, ok.tolist(), diff.tolist(),
                                                     entries.tolist(), strict=True):
                if good and (i not in first or j < first[i][0]):
                    first[i] = (j, net, op, dv, de)
        for i in pending:
            if i in first:
                j, net, op, dv, de = first[i]
                children[is_body[i]].put(i, net)
                tries[i] = spent + j + 1
                success[i], changed[i], operator[i] = True, dv, op
                synapses_changed[i] = de
            else:
                tries[i] = spent + k
        spent += k
        pending = [i for i in pending if i not in first]

    def tensor(values: list, dtype: torch.dtype) -> Tensor:
        return torch.tensor(values, dtype=dtype, device=dev)

    report = MutationReport(
        kind=tensor([KIND_BODY if b else KIND_CONTROL for b in is_body], torch.long),
        voxels_changed=tensor(changed, torch.long),
        success=tensor(success, torch.bool),
        tries=tensor(tries, torch.long),
        operator=tensor(operator, torch.long),
        synapses_changed=tensor(synapses_changed, torch.long),
    )
    return Genomes(children[True].to_cppn(dev), children[False].to_cppn(dev)), report
