"""Keep the largest face-connected (6-neighbour) component of each voxel grid.

As in Cheney et al. 2018, only the largest face-connected component of the cells the body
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


def _neighbour_min(padded: Tensor) -> Tensor:
    """[B, X+2, Y+2, Z+2] labels with a border of `empty` -> [B, X, Y, Z] minimum over
    each cell and its 6 face neighbours."""
    c = padded[:, 1:-1, 1:-1, 1:-1]
    out = torch.minimum(c, padded[:, :-2, 1:-1, 1:-1])
    out = torch.minimum(out, padded[:, 2:, 1:-1, 1:-1])
    out = torch.minimum(out, padded[:, 1:-1, :-2, 1:-1])
    out = torch.minimum(out, padded[:, 1:-1, 2:, 1:-1])
    out = torch.minimum(out, padded[:, 1:-1, 1:-1, :-2])
    return torch.minimum(out, padded[:, 1:-1, 1:-1, 2:])


def component_labels(present: Tensor) -> Tensor:
    """Label face-connected components.

    Args:
        present: [B, X, Y, Z] bool.

    Returns:
        [B, G] int64, per cell (C order) the smallest flat index of its component,
        or G for empty cells.
    """
    b, x, y, z = present.shape
    g = x * y * z
    dev = present.device
    empty = g
    dtype = torch.int32 if g < 2**31 - 1 else torch.long  # half the memory traffic
    flat_index = torch.arange(g, device=dev, dtype=dtype).expand(b, g).reshape(present.shape)
    padded = torch.full((b, x + 2, y + 2, z + 2), empty, dtype=dtype, device=dev)
    inner = padded[:, 1:-1, 1:-1, 1:-1]
    inner.copy_(torch.where(present, flat_index, empty))
    # Labels with a trailing `empty` entry, so that pointer jumping needs no sentinel.
    jump = torch.full((b, g + 1), empty, dtype=torch.long, device=dev)
    while True:
        new = torch.where(present, _neighbour_min(padded), empty).reshape(b, g)
        jump[:, :g] = new
        for _ in range(2):  # pointer jumping: label <- label of the cell it names
            jump[:, :g] = jump.gather(1, jump[:, :g])
        new = jump[:, :g].to(dtype).view(present.shape)
        if torch.equal(new, inner):
            return new.reshape(b, g).long()
        inner.copy_(new)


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
    if present.numel() == 0:
        return present.clone()
    labels = component_labels(present)  # [B, G]
    g = labels.shape[1]
    sizes = torch.zeros(b, g + 1, dtype=torch.long, device=present.device)
    sizes.scatter_add_(1, labels, torch.ones_like(labels))
    best = sizes[:, :g].argmax(1, keepdim=True)  # first maximum: the smallest label
    return ((labels == best) & present.reshape(b, g)).view(present.shape)
