"""Initial populations redrawn until viable, and mutation retried until the phenotype changes.

The rules of Cheney et al. (2018), as the authors' code has them:
- An initial body network (`genome.draws.random_network`) is redrawn until its body
  is viable; the controller network is drawn once.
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
edits are host-side Python (`genome.operators`). Randomness: trial t (rows
t*per_trial .. (t+1)*per_trial - 1) draws only from generators[t], in a fixed order
that depends only on its own rows, so a trial's genomes are bit-identical whatever
other trials share the batch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch

from torchsoft.body.morphology import frequency_from_outputs, material_from_outputs
from torchsoft.body.viability import is_viable
from torchsoft.control.neural import synapses_from_outputs
from torchsoft.genome.config import N_CONTROL_OUTPUTS, GenomeConfig
from torchsoft.genome.cppn import CPPN, evaluate, grid_inputs
from torchsoft.genome.draws import check_batch, draw_networks, draw_normal, draw_uniform
from torchsoft.genome.genomes import Genomes
from torchsoft.genome.operators import N_NORMALS, N_UNIFORMS, OPERATORS, HostNet, choose_operator
from torchsoft.genome.rows import HostRows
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
    check_batch(None, generators, per_trial, resolution)
    n = len(generators) * per_trial
    nbo = cfg.n_body_outputs
    body = HostRows.empty(n, cfg, nbo)
    control = HostRows.empty(n, cfg, cfg.n_control_outputs)
    inputs = grid_inputs(resolution, device)
    pending = list(range(n))
    for draw in range(cfg.max_init_draws):
        nets = draw_networks(pending, per_trial, generators, nbo, cfg)
        if draw == 0:
            for i, net in draw_networks(pending, per_trial, generators,
                                         cfg.n_control_outputs, cfg).items():
                control.put(i, net)
        cand = HostRows.from_nets([nets[i] for i in pending], cfg, nbo)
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


@dataclasses.dataclass(frozen=True, slots=True)
class Change:
    """What a rule finds of M edited networks against their parents' phenotypes.

    Fields:
        ok: [M] bool, the child counts: its phenotype changed as its kind requires.
        voxels: [M] long, cells whose material changed (body children; else 0).
        synapses: [M] long, synapse entries that changed (neural controller children).
    """

    ok: Tensor
    voxels: Tensor
    synapses: Tensor


ChangeRule = Callable[[CPPN, Tensor], Change]


def change_rules(parents: Genomes, inputs: Tensor, resolution: int, cfg: GenomeConfig
                 ) -> dict[int, ChangeRule]:
    """{kind: rule}: whether an edited network changed its parent's phenotype, per kind of
    child, as ``rule(nets, idx)`` for M networks of the parents at rows ``idx`` [M].

    - KIND_BODY: a viable body that differs in at least ``cfg.min_voxels_changed`` cells;
    - KIND_CONTROL, phase controller: some muscle's phase, or the frequency, changed;
    - KIND_CONTROL, neural controller: some present voxel's synapses changed.
    """
    nbo = cfg.n_body_outputs
    p_material = material_from_outputs(evaluate(parents.body, inputs, nbo),
                                       resolution).flatten(1)  # [N, G]
    p_control = evaluate(parents.control, inputs, cfg.n_control_outputs)  # [N, 2 | 32, G]

    def body(nets: CPPN, idx: Tensor) -> Change:
        material = _body_phenotype(nets, inputs, resolution, cfg)
        diff = (material.flatten(1) != p_material[idx]).sum(1)
        viable = is_viable(material, min_filled=cfg.min_filled, min_muscle=cfg.min_muscle)
        return Change(viable & (diff >= cfg.min_voxels_changed), diff, torch.zeros_like(idx))

    if cfg.controller == "neural":
        p_synapses = synapses_from_outputs(p_control, resolution).flatten(1, 3)  # [N, G, 16]
        p_present = p_material > 0

        def control(nets: CPPN, idx: Tensor) -> Change:
            out = evaluate(nets, inputs, cfg.n_control_outputs)
            new = synapses_from_outputs(out, resolution).flatten(1, 3) != p_synapses[idx]
            ok = (new & p_present[idx, :, None]).flatten(1).any(1)  # some voxel's
            return Change(ok, torch.zeros_like(idx), new.flatten(1).sum(1))  # every cell
    else:
        p_phase = p_control[:, 0]
        p_freq = frequency_from_outputs(p_control, cfg.frequency_base, cfg.frequency_gain)
        p_muscle = p_material == MUSCLE

        def control(nets: CPPN, idx: Tensor) -> Change:
            out = evaluate(nets, inputs, N_CONTROL_OUTPUTS)
            freq = frequency_from_outputs(out, cfg.frequency_base, cfg.frequency_gain)
            moved = ((out[:, 0] != p_phase[idx]) & p_muscle[idx]).any(1)
            zero = torch.zeros_like(idx)
            return Change(moved | (freq != p_freq[idx]), zero, zero)

    return {KIND_BODY: body, KIND_CONTROL: control}


@single_threaded
def mutate(parents: Genomes, generators: list[torch.Generator], per_trial: int,
           resolution: int, cfg: GenomeConfig) -> tuple[Genomes, MutationReport]:
    """One mutant child per parent row, retried until its phenotype changes
    (:func:`change_rules`).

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
    check_batch(n, generators, per_trial, resolution)
    dev = parents.device
    rules = change_rules(parents, grid_inputs(resolution, dev), resolution, cfg)

    kind: list[int] = []
    for g in generators:  # which network each child mutates
        kind += [KIND_BODY if u < cfg.body_probability else KIND_CONTROL
                 for u in draw_uniform(g, (per_trial,))]
    outputs = {KIND_BODY: cfg.n_body_outputs, KIND_CONTROL: cfg.n_control_outputs}
    networks = {KIND_BODY: parents.body, KIND_CONTROL: parents.control}
    rows = {k: HostRows.from_cppn(networks[k], outputs[k]) for k in rules}
    children = {k: HostRows.from_cppn(networks[k], outputs[k]) for k in rules}
    originals = [rows[kind[i]].get(i) for i in range(n)]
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
        cand: dict[int, list[tuple[int, int, HostNet, int]]] = {k_: [] for k_ in rules}
        for t, g in enumerate(generators):
            mine = [i for i in pending if i // per_trial == t]
            if not mine:
                continue
            us = draw_uniform(g, (len(mine), k, N_UNIFORMS))
            zs = draw_normal(g, (len(mine), k, N_NORMALS))
            for i, ui, zi in zip(mine, us, zs, strict=True):
                for j, (u, z) in enumerate(zip(ui, zi, strict=True)):
                    net = originals[i].copy()
                    op = choose_operator(u[0], cfg)
                    if OPERATORS[op](net, u[1], u[2], z, cfg):
                        cand[kind[i]].append((i, j, net, op))
        first: dict[int, tuple[int, HostNet, int, int, int]] = {}  # child -> earliest success
        for child_kind, items in cand.items():
            if not items:
                continue
            idx = torch.tensor([it[0] for it in items], dtype=torch.long, device=dev)
            nets = HostRows.from_nets([it[2] for it in items], cfg,
                                      rows[child_kind].n_outputs).to_cppn(dev)
            c = rules[child_kind](nets, idx)
            for (i, j, net, op), good, dv, de in zip(items, c.ok.tolist(), c.voxels.tolist(),
                                                     c.synapses.tolist(), strict=True):
                if good and (i not in first or j < first[i][0]):
                    first[i] = (j, net, op, dv, de)
        for i in pending:
            if i in first:
                j, net, op, dv, de = first[i]
                children[kind[i]].put(i, net)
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
        kind=tensor(kind, torch.long),
        voxels_changed=tensor(changed, torch.long),
        success=tensor(success, torch.bool),
        tries=tensor(tries, torch.long),
        operator=tensor(operator, torch.long),
        synapses_changed=tensor(synapses_changed, torch.long),
    )
    return Genomes(children[KIND_BODY].to_cppn(dev), children[KIND_CONTROL].to_cppn(dev)), report
