"""Batched compositional pattern-producing networks (CPPNs) as padded tensors.

A CPPN is a small acyclic network queried once per grid cell (Cheney et al. 2018). Its
inputs are the cell's coordinates x, y, z scaled to [-1, 1], the distance d from the
grid centre scaled to [-1, 1], and a bias b = 1. Every hidden and output node sums
its weighted inputs, applies one of 8 functions and then, as in the authors' code
(Cheney et al. 2018), squashes the result with 2/(1+e^-x) - 1. The original
"sigmoid" function is the identity before that squash, so a sigmoid node computes
2/(1+e^-x) - 1 once.

Layout of one network with node capacity C and edge capacity E:
    slots 0..4       the inputs x, y, z, d, b (func = INPUT_SLOT)
    slots 5..5+O-1   the O outputs (always present)
    later slots      hidden nodes, or EMPTY_SLOT
    links            (src, dst, weight) in slots where edge_mask is True; the valid
                     links of a network are kept as a prefix, in a canonical order

`evaluate` runs every network of a batch over every grid cell in one pass: node
depths come from a batched longest-path relaxation, then the nodes are computed
depth by depth, each summing its in-links in link-slot order (CPU: a serial
index_add_; CUDA: a padded in-link table summed column by column, never atomics).
So a network's output is bit-identical whatever else is in the batch.
"""

from __future__ import annotations

import dataclasses
import functools

import torch

from torchsoft.genome.config import N_INPUTS
from torchsoft.types import Tensor

FUNCTION_NAMES = ("sigmoid", "sin", "abs", "neg_abs", "square", "neg_square", "sqrt_abs",
                  "neg_sqrt_abs")
N_FUNCTIONS = len(FUNCTION_NAMES)
SIGMOID = 0
EMPTY_SLOT = -1
INPUT_SLOT = -2
INPUT_NAMES = ("x", "y", "z", "d", "b")
FORCE_PADDED = False  # use the CUDA summation path on CPU too (for tests)


def squash(x: Tensor) -> Tensor:
    """The output squash of the original code, 2/(1+e^-x) - 1, in (-1, 1)."""
    t = torch.neg(x).exp_().add_(1.0)
    return torch.div(2.0, t).sub_(1.0)


def apply_function(x: Tensor, func: int) -> Tensor:
    """Node function `func` (an index into FUNCTION_NAMES) before the squash, on a new tensor.

    Args:
        x: [K, G] summed inputs of K nodes over G cells.
    """
    if func == 0:  # sigmoid: the squash alone
        return x.clone()
    if func == 1:
        return torch.sin(x)
    if func in (2, 3):
        out = torch.abs(x)
    elif func in (4, 5):
        out = x * x
    else:
        out = torch.abs(x).sqrt_()
    return out.neg_() if func in (3, 5, 7) else out


@functools.lru_cache(maxsize=32)
def _grid_inputs_cpu(resolution: int) -> Tensor:
    r = resolution
    axis = torch.arange(r, dtype=torch.float64) * 2.0 / (r - 1) - 1.0
    x, y, z = torch.meshgrid(axis, axis, axis, indexing="ij")
    dist = torch.sqrt(x * x + y * y + z * z)
    lo, hi = dist.min(), dist.max()
    # As the orig's nan_to_num: at R=2 every cell is equally far and d is -1.
    d = 2.0 * torch.nan_to_num((dist - lo) / (hi - lo)) - 1.0
    b = torch.ones_like(x)
    return torch.stack([x, y, z, d, b]).reshape(N_INPUTS, r**3).to(torch.float32)


def grid_inputs(resolution: int, device: torch.device | str = "cpu") -> Tensor:
    """The CPPN inputs of an R*R*R grid, [5, G] float32, cells in C order of (x, y, z).

    Coordinates are min-max scaled cell indices, 2i/(R-1) - 1, as in the original
    code, so a grid of 2R-1 cells contains every cell centre of the grid of R.
    """
    if isinstance(resolution, bool) or not isinstance(resolution, int) or resolution < 2:
        raise ValueError(f"resolution: must be an integer >= 2, got {resolution!r}")
    return _grid_inputs_cpu(resolution).to(device)


@dataclasses.dataclass(frozen=True, slots=True)
class CPPN:
    """N networks of one kind (body or controller), padded to fixed capacities.

    Attributes:
        func: [N, C] int64, function id per node slot; INPUT_SLOT for inputs,
            EMPTY_SLOT for unused slots.
        src: [N, E] int64, source node slot of each link (0 where unused).
        dst: [N, E] int64, target node slot of each link (0 where unused).
        weight: [N, E] float32, link weights in [-bound, bound] (0 where unused).
        edge_mask: [N, E] bool, links in use.
    """

    func: Tensor
    src: Tensor
    dst: Tensor
    weight: Tensor
    edge_mask: Tensor

    def __post_init__(self) -> None:
        n, c = self.func.shape
        for name in ("src", "dst", "weight", "edge_mask"):
            t = getattr(self, name)
            if t.dim() != 2 or t.shape[0] != n:
                raise ValueError(f"{name}: expected shape [{n}, E], got {list(t.shape)}")
            if t.shape != self.src.shape:
                raise ValueError(f"{name}: expected the shape of src, got {list(t.shape)}")
        if c <= N_INPUTS:
            raise ValueError(f"func: node capacity must exceed {N_INPUTS}, got {c}")

    @property
    def node_capacity(self) -> int:
        return self.func.shape[1]

    @property
    def edge_capacity(self) -> int:
        return self.src.shape[1]

    def __len__(self) -> int:
        return self.func.shape[0]

    def __getitem__(self, index) -> CPPN:
        return CPPN(*(getattr(self, f.name)[index] for f in dataclasses.fields(self)))

    def to(self, device: torch.device | str) -> CPPN:
        return CPPN(*(getattr(self, f.name).to(device) for f in dataclasses.fields(self)))

    @staticmethod
    def cat(parts: list[CPPN]) -> CPPN:
        if not parts:
            raise ValueError("CPPN.cat: need at least one batch")
        caps = {(p.node_capacity, p.edge_capacity) for p in parts}
        if len(caps) != 1:
            raise ValueError(f"CPPN.cat: all batches must share capacities, got {sorted(caps)}")
        return CPPN(*(torch.cat([getattr(p, f.name) for p in parts])
                      for f in dataclasses.fields(CPPN)))


def node_depths(net: CPPN) -> Tensor:
    """Longest-path depth of every node, [N, C] int64: inputs 0, other nodes >= 1.

    A batched Bellman-Ford style relaxation on max; integer max makes it exact and
    order independent. Empty slots get depth 0.
    """
    n, c = net.func.shape
    active = net.func != EMPTY_SLOT
    depth = torch.where(active & (net.func != INPUT_SLOT), 1, 0).flatten()  # [N*C]
    e_n, e_k = torch.nonzero(net.edge_mask, as_tuple=True)
    base = e_n * c
    s = base + net.src[e_n, e_k]
    d = base + net.dst[e_n, e_k]
    for _ in range(c):
        new = depth.scatter_reduce(0, d, depth[s] + 1, reduce="amax", include_self=True)
        if torch.equal(new, depth):
            break
        depth = new
    else:
        raise ValueError("CPPN: a network contains a cycle")
    return depth.view(n, c)


def _in_link_table(s: Tensor, d: Tensor, w: Tensor, k: int) -> tuple[Tensor, Tensor, Tensor]:
    """Each node's in-links, in order, padded: ([K, D] sources, [K, D] weights, [K] counts)."""
    d_sorted, order = torch.sort(d, stable=True)
    in_degree = torch.bincount(d, minlength=k)
    starts = torch.cumsum(in_degree, 0) - in_degree
    rank = torch.arange(d.numel(), device=d.device) - starts[d_sorted]
    width = max(int(in_degree.max()) if d.numel() else 0, 1)
    table_src = torch.zeros(k, width, dtype=torch.long, device=d.device)
    table_w = torch.zeros(k, width, dtype=w.dtype, device=d.device)
    table_src[d_sorted, rank] = s[order]
    table_w[d_sorted, rank] = w[order]
    return table_src, table_w, in_degree


def _padded_sum(table: tuple[Tensor, Tensor, Tensor], nodes: Tensor, values: Tensor) -> Tensor:
    """Sum the in-links of `nodes` one column at a time: a fixed order without atomics."""
    table_src, table_w, in_degree = table
    src, w = table_src[nodes], table_w[nodes]
    acc = torch.zeros(nodes.numel(), values.shape[1], dtype=values.dtype, device=values.device)
    for j in range(int(in_degree[nodes].max())):
        acc = acc + values[src[:, j]] * w[:, j, None]
    return acc


def evaluate(net: CPPN, inputs: Tensor, n_outputs: int) -> Tensor:
    """Evaluate N networks over G cells in one batched pass.

    Args:
        net: N networks with node capacity C.
        inputs: [5, G] float32, the CPPN inputs (see `grid_inputs`).
        n_outputs: O, outputs held in slots 5..5+O-1.

    Returns:
        [N, O, G] float32, every output in (-1, 1).
    """
    n, c = net.func.shape
    g = inputs.shape[1]
    dev = net.func.device
    depth = node_depths(net).flatten()  # [N*C]
    func = net.func.flatten()
    active = torch.nonzero(func != EMPTY_SLOT, as_tuple=True)[0]  # [K] flat slots
    k = active.numel()
    # Rows of `values` are the active nodes sorted by (depth, function), so that the
    # nodes of one depth and function are one contiguous slice.
    node_depth = depth[active]
    key = node_depth * N_FUNCTIONS + func[active].clamp(min=0)
    key_sorted, node_order = torch.sort(key, stable=True)
    n_levels = int(node_depth.max()) if k > 0 else 0
    bounds = torch.searchsorted(
        key_sorted, torch.arange((n_levels + 1) * N_FUNCTIONS + 1, device=dev)).tolist()
    sorted_slots = active[node_order]  # [K]
    compact = torch.full((n * c,), -1, dtype=torch.long, device=dev)
    compact[sorted_slots] = torch.arange(k, device=dev)
    values = torch.empty(k, g, dtype=inputs.dtype, device=dev)  # [K, G]; set depth by depth
    n_in = bounds[N_FUNCTIONS]  # depth 0: the inputs
    values[:n_in] = inputs[sorted_slots[:n_in] % c]

    e_n, e_k = torch.nonzero(net.edge_mask, as_tuple=True)  # row-major: link-slot order
    s = compact[e_n * c + net.src[e_n, e_k]]
    d = compact[e_n * c + net.dst[e_n, e_k]]
    w = net.weight[e_n, e_k].to(inputs.dtype)
    # Group links by their target's depth; the stable sort keeps each network's links,
    # and so each node's sum, in link-slot order.
    edge_depth, order = torch.sort(key_sorted[d] // N_FUNCTIONS, stable=True)
    s, d, w = s[order], d[order], w[order]
    edge_bounds = torch.searchsorted(edge_depth, torch.arange(n_levels + 2, device=dev)).tolist()
    padded = _in_link_table(s, d, w, k) if dev.type != "cpu" or FORCE_PADDED else None
    for level in range(1, n_levels + 1):
        lo, hi = bounds[level * N_FUNCTIONS], bounds[(level + 1) * N_FUNCTIONS]
        if lo == hi:
            continue
        if padded is None:
            # CPU index_add_ adds the rows serially in index order: deterministic.
            e_lo, e_hi = edge_bounds[level], edge_bounds[level + 1]
            acc = torch.zeros(hi - lo, g, dtype=inputs.dtype, device=dev)
            acc.index_add_(0, d[e_lo:e_hi] - lo, values[s[e_lo:e_hi]] * w[e_lo:e_hi, None])
        else:
            acc = _padded_sum(padded, torch.arange(lo, hi, device=dev), values)
        for f in range(N_FUNCTIONS):
            f_lo, f_hi = bounds[level * N_FUNCTIONS + f : level * N_FUNCTIONS + f + 2]
            if f_lo < f_hi:
                values[f_lo:f_hi] = squash(apply_function(acc[f_lo - lo:f_hi - lo], f))

    out_slots = torch.arange(N_INPUTS, N_INPUTS + n_outputs, device=dev)
    rows = compact[(torch.arange(n, device=dev)[:, None] * c + out_slots).flatten()]
    if bool((rows < 0).any()):
        raise ValueError("CPPN: an output slot is empty")
    return values[rows].view(n, n_outputs, g)
