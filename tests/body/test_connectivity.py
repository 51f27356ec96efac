"""largest_component against scipy.ndimage.label on thousands of random grids."""

import numpy as np
import pytest
import torch
from scipy import ndimage

from torchsoft.body import component_labels, largest_component

FACES = ndimage.generate_binary_structure(3, 1)  # 6-neighbour connectivity


def scipy_largest(grid: np.ndarray) -> np.ndarray:
    labels, n = ndimage.label(grid, structure=FACES)
    if n == 0:
        return np.zeros_like(grid, dtype=bool)
    sizes = np.bincount(labels.ravel())[1:]
    return labels == (1 + int(np.argmax(sizes)))  # ties: the first label scipy assigns


@pytest.mark.parametrize("resolution, count", [(5, 3000), (10, 1000)])
def test_equals_scipy_on_random_grids(resolution, count):
    gen = torch.Generator().manual_seed(resolution)
    density = torch.rand(count, 1, 1, 1, generator=gen) * 0.8 + 0.1  # sparse to dense
    present = torch.rand(count, resolution, resolution, resolution, generator=gen) < density
    got = largest_component(present).numpy()
    grids = present.numpy()
    for i in range(count):
        np.testing.assert_array_equal(got[i], scipy_largest(grids[i]), err_msg=f"grid {i}")


def test_labels_are_the_smallest_flat_index_of_each_component():
    gen = torch.Generator().manual_seed(0)
    present = torch.rand(200, 4, 6, 3, generator=gen) < 0.5
    labels = component_labels(present).numpy()
    for i in range(200):
        lab, n = ndimage.label(present[i].numpy(), structure=FACES)
        flat = lab.ravel()
        for c in range(1, n + 1):
            cells = np.flatnonzero(flat == c)
            assert (labels[i][cells] == cells.min()).all()
        assert (labels[i][flat == 0] == flat.size).all()


def test_long_snake_and_edge_cases():
    r = 10
    snake = np.zeros((r, r, r), bool)  # a boustrophedon path through every other row
    for z in range(0, r, 2):
        for y in range(0, r, 2):
            snake[:, y, z] = True
            if y + 2 < r:
                snake[-1 if (y // 2) % 2 == 0 else 0, y + 1, z] = True
        if z + 2 < r:
            snake[0 if ((r - 1) // 2) % 2 == 0 else -1, r - 2, z + 1] = True
    grids = torch.from_numpy(np.stack([snake, np.zeros_like(snake), np.ones_like(snake)]))
    got = largest_component(grids).numpy()
    for i in range(3):
        np.testing.assert_array_equal(got[i], scipy_largest(grids[i].numpy()))
    assert got[2].all() and not got[1].any()


def test_ties_go_to_the_first_component_in_c_order():
    present = torch.zeros(1, 5, 5, 5, dtype=torch.bool)
    present[0, 4, 4, 3:5] = True  # later in C order
    present[0, 0, 0, 0:2] = True
    got = largest_component(present)
    assert got[0, 0, 0, :2].all() and not got[0, 4].any()


def test_rejects_non_bool_input():
    with pytest.raises(ValueError, match="present"):
        largest_component(torch.zeros(1, 2, 2, 2))
