"""The six CPPN mutation operators, on one host-side network (Cheney et al. 2018).

Facts from the authors' code (Cheney et al. 2018), reimplemented here:
- remove node: a random hidden node goes; every in-link (s, n, a) and out-link
  (n, d, b) pair is bridged by a link (s, d) of weight a*b, which replaces any
  existing (s, d) link (as networkx's add_edge did);
- remove link: a random link goes;
- add node: a random link (s, d, w) is split into (s, n, w) and (n, d, 1.0); the new
  node n computes "sigmoid" (or, by option, a random function);
- add link: a uniformly random pair (a, b) with a not an output, b not an input, no
  link between them either way, and no path b -> a (so the network stays acyclic),
  gets weight +-0.1;
- mutate weight: w <- clip(w + N(0, sigma^2), -1, 1), redrawn while it is unchanged;
- mutate function: a random hidden or output node gets a different one of the 8
  functions.
Dangling hidden nodes (no in-links or no out-links) are pruned after each edit.

An edit that is impossible (no hidden node, no link, no free pair, or a full node or
link capacity) leaves the network unchanged and reports False; the caller retries.

The network is held as Python lists, because these edits are tiny and irregular;
a network has a few dozen links, and each edit costs microseconds. Every random
number comes from the caller, drawn from a torch.Generator.
"""

from __future__ import annotations

import numpy as np

from torchsoft.genome.config import N_INPUTS, GenomeConfig
from torchsoft.genome.cppn import EMPTY_SLOT, INPUT_SLOT, N_FUNCTIONS, SIGMOID

OPERATOR_NAMES = ("remove_node", "remove_link", "add_node", "add_link", "mutate_weight",
                  "mutate_function")
N_UNIFORMS = 3  # per edit: operator, element, sign or function
N_NORMALS = 4  # per edit: weight perturbations, tried in turn until one changes w


def f32(x: float) -> float:
    """Round a Python float to the nearest float32, as the tensors store it."""
    return float(np.float32(x))


class HostNet:
    """One mutable network: node functions by slot, and links (src, dst, weight)."""

    __slots__ = ("func", "edges", "n_outputs", "edge_capacity")

    def __init__(self, func: list[int], edges: list[tuple[int, int, float]], n_outputs: int,
                 edge_capacity: int) -> None:
        self.func = func
        self.edges = edges
        self.n_outputs = n_outputs
        self.edge_capacity = edge_capacity

    @staticmethod
    def minimal(node_capacity: int, edge_capacity: int, n_outputs: int) -> HostNet:
        """Every input linked to every output with weight 0 (the orig's starting point)."""
        func = ([INPUT_SLOT] * N_INPUTS + [SIGMOID] * n_outputs
                + [EMPTY_SLOT] * (node_capacity - N_INPUTS - n_outputs))
        edges = [(i, N_INPUTS + o, 0.0) for i in range(N_INPUTS) for o in range(n_outputs)]
        return HostNet(func, edges, n_outputs, edge_capacity)

    def copy(self) -> HostNet:
        return HostNet(list(self.func), list(self.edges), self.n_outputs, self.edge_capacity)

    @property
    def n_io(self) -> int:
        return N_INPUTS + self.n_outputs

    def hidden(self) -> list[int]:
        f = self.func
        return [j for j in range(self.n_io, len(f)) if f[j] != EMPTY_SLOT]


def prune(net: HostNet) -> None:
    """Remove hidden nodes without in-links or out-links, until none is left."""
    while True:
        has_in = {e[1] for e in net.edges}
        has_out = {e[0] for e in net.edges}
        dead = {j for j in net.hidden() if j not in has_in or j not in has_out}
        if not dead:
            return
        for j in dead:
            net.func[j] = EMPTY_SLOT
        net.edges = [e for e in net.edges if e[0] not in dead and e[1] not in dead]


def remove_node(net: HostNet, u1: float, u2: float, z: list[float], cfg: GenomeConfig) -> bool:
    hidden = net.hidden()
    if not hidden:
        return False
    n = hidden[int(u1 * len(hidden))]
    ins = [(e[0], e[2]) for e in net.edges if e[1] == n]
    outs = [(e[1], e[2]) for e in net.edges if e[0] == n]
    kept = [e for e in net.edges if e[0] != n and e[1] != n]
    where = {(e[0], e[1]): i for i, e in enumerate(kept)}
    for s, a in ins:
        for d, b in outs:
            link = (s, d, f32(a * b))
            i = where.get((s, d))
            if i is None:
                where[(s, d)] = len(kept)
                kept.append(link)
            else:
                kept[i] = link
    if len(kept) > net.edge_capacity:
        return False
    net.edges = kept
    net.func[n] = EMPTY_SLOT
    prune(net)
    return True


def remove_link(net: HostNet, u1: float, u2: float, z: list[float], cfg: GenomeConfig) -> bool:
    if not net.edges:
        return False
    del net.edges[int(u1 * len(net.edges))]
    prune(net)
    return True


def add_node(net: HostNet, u1: float, u2: float, z: list[float], cfg: GenomeConfig) -> bool:
    if not net.edges or len(net.edges) >= net.edge_capacity:
        return False
    try:
        n = net.func.index(EMPTY_SLOT, net.n_io)
    except ValueError:
        return False
    i = int(u1 * len(net.edges))
    s, d, w = net.edges[i]
    net.edges[i] = (s, n, w)
    net.edges.append((n, d, 1.0))
    net.func[n] = SIGMOID if cfg.new_node_function == "sigmoid" else int(u2 * N_FUNCTIONS)
    return True


def descendants(net: HostNet) -> dict[int, int]:
    """Bit mask of the nodes reachable from each active node."""
    children: dict[int, list[int]] = {j: [] for j, f in enumerate(net.func) if f != EMPTY_SLOT}
    indegree = dict.fromkeys(children, 0)
    for s, d, _ in net.edges:
        children[s].append(d)
        indegree[d] += 1
    order = [j for j, k in indegree.items() if k == 0]
    for j in order:  # Kahn's algorithm; `order` grows while it is walked
        for c in children[j]:
            indegree[c] -= 1
            if indegree[c] == 0:
                order.append(c)
    desc: dict[int, int] = {}
    for j in reversed(order):
        m = 0
        for c in children[j]:
            m |= (1 << c) | desc[c]
        desc[j] = m
    return desc


def add_link(net: HostNet, u1: float, u2: float, z: list[float], cfg: GenomeConfig) -> bool:
    if len(net.edges) >= net.edge_capacity:
        return False
    desc = descendants(net)
    n_io = net.n_io
    sources = 0
    targets = []
    for j, f in enumerate(net.func):
        if f == EMPTY_SLOT:
            continue
        if j < N_INPUTS or j >= n_io:
            sources |= 1 << j
        if j >= N_INPUTS:
            targets.append(j)
    linked_in = dict.fromkeys(targets, 0)
    for s, d, _ in net.edges:
        linked_in[d] |= 1 << s
    choices = []
    total = 0
    for b in targets:
        valid = sources & ~(desc[b] | (1 << b) | linked_in[b])
        if valid:
            choices.append((b, valid))
            total += valid.bit_count()
    if total == 0:
        return False
    r = int(u1 * total)
    pick = 0
    while r >= choices[pick][1].bit_count():
        r -= choices[pick][1].bit_count()
        pick += 1
    b, valid = choices[pick]
    a = -1
    while r >= 0:  # the r-th set bit of `valid`
        low = valid & -valid
        a = low.bit_length() - 1
        valid ^= low
        r -= 1
    w = cfg.add_link_weight if u2 > 0.5 else -cfg.add_link_weight
    net.edges.append((a, b, f32(w)))
    return True


def mutate_weight(net: HostNet, u1: float, u2: float, z: list[float], cfg: GenomeConfig) -> bool:
    if not net.edges:
        return False
    i = int(u1 * len(net.edges))
    s, d, w = net.edges[i]
    bound = cfg.weight_bound
    for zk in z:
        new = f32(min(max(w + cfg.weight_sigma * zk, -bound), bound))
        if new != w:
            net.edges[i] = (s, d, new)
            return True
    return False


def mutate_function(net: HostNet, u1: float, u2: float, z: list[float],
                    cfg: GenomeConfig) -> bool:
    f = net.func
    nodes = [j for j in range(N_INPUTS, len(f)) if f[j] != EMPTY_SLOT]
    n = nodes[int(u1 * len(nodes))]
    k = int(u2 * (N_FUNCTIONS - 1))
    f[n] = k if k < f[n] else k + 1
    return True


OPERATORS = (remove_node, remove_link, add_node, add_link, mutate_weight, mutate_function)
REMOVE_NODE, REMOVE_LINK, ADD_NODE, ADD_LINK, MUTATE_WEIGHT, MUTATE_FUNCTION = range(6)


def choose_operator(u0: float, cfg: GenomeConfig) -> int:
    """Pick an operator id with odds cfg.operator_weights."""
    total = sum(cfg.operator_weights)
    acc = 0.0
    for i, w in enumerate(cfg.operator_weights):
        acc += w / total
        if u0 < acc and w > 0:
            return i
    return max(i for i, w in enumerate(cfg.operator_weights) if w > 0)
