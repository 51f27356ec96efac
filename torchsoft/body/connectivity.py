"""Keep the largest face-connected (6-neighbour) component of each voxel grid.

SPEC section 1: only the largest face-connected component of the cells the body
CPPN marks present becomes the robot. The authors' flood fill had a bug (it kept
the last component it visited rather than the largest); this is a batched tensor
algorithm instead, checked against `scipy.ndimage.label`.

Method: every present cell starts labelled with its own flat index. Each sweep takes
the minimum label over the cell and its 6 face neighbours, then jumps pointers
(label <- label of the cell it names), which shortens long chains geometrically.
The fixed point labels each component with its smallest flat index. The largest
component wins; ties go to the component with the smallest label, i.e. the one that
`scipy.ndimage.label` numbers first.
"""

from __future__ import annotations

import torch

from torchsoft.types import Tensor


def _neighbour_min(labels: Tensor) -> Tensor:
    """[B, X, Y, Z] -> the minimum over each cell and its 6 face neighbours."""
    out = labels.clone()
    for dim in (1, 2, 3):
        n = labels.shape[dim]
        if n < 2:
            continue
        lo = labels.narrow(dim, 0, n - 1)
        hi = labels.narrow(dim, 1, n - 1)
        out.narrow(dim, 1, n - 1).copy_(torch.minimum(out.narrow(dim, 1, n - 1), lo))
        out.narrow(dim, 0, n - 1).copy_(torch.minimum(out.narrow(dim, 0, n - 1), hi))
    return out


def component_labels(present: Tensor) -> Tensor:
    """Label face-connected components.

    Args:
        present: [B, X, Y, Z] bool.

    Returns:
        [B, G] int64, per cell (C order) the smallest flat index of its component,
        or G for empty cells.
    """
    b = present.shape[0]
    g = present[0].numel() if b > 0 else 0
    dev = present.device
    empty = g
    flat_index = torch.arange(g, device=dev).expand(b, g).reshape(present.shape)
    labels = torch.where(present, flat_index, empty)  # [B, X, Y, Z]
    sentinel = torch.full((b, 1), empty, dtype=torch.long, device=dev)
    while True:
        new = torch.where(present, _neighbour_min(labels), empty).reshape(b, g)
        for _ in range(2):  # pointer jumping; labels only ever decrease
            new = torch.cat([new, sentinel], 1).gather(1, new)
        new = new.view(present.shape)
        if torch.equal(new, labels):
            return labels.reshape(b, g)
        labels = new


def largest_component(present: Tensor) -> Tensor:
    """The largest face-connected component of each grid.

    Args:
        present: [B, X, Y, Z] bool, cells that hold a voxel.

    Returns:
        [B, X, Y, Z] bool, the cells of each grid's largest component (all False
        for an empty grid). Ties go to the component scipy.ndimage.label numbers first.
    """
    if present.dim() != 4 or present.dtype != torch.bool:
        raise ValueError(f"present: expected a bool tensor [B, X, Y, Z], got "
                         f"{present.dtype} {list(present.shape)}")
    b = present.shape[0]
    if b == 0 or present.numel() == 0:
        return present.clone()
    labels = component_labels(present)  # [B, G]
    g = labels.shape[1]
    sizes = torch.zeros(b, g + 1, dtype=torch.long, device=present.device)
    sizes.scatter_add_(1, labels, torch.ones_like(labels))
    best = sizes[:, :g].argmax(1, keepdim=True)  # first maximum: the smallest label
    return ((labels == best) & present.reshape(b, g)).view(present.shape)
