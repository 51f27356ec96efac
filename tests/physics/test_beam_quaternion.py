"""The beam model's quaternion helpers against closed forms (atan2, the rotation formula)."""

from __future__ import annotations

import pytest
import torch

from torchsoft.physics.beam import quaternion as qt


def unit_quaternions(n: int, seed: int) -> torch.Tensor:
    """Random rotations of every size, and small ones near the identity and near pi."""
    g = torch.Generator().manual_seed(seed)
    q = torch.randn(4, n, generator=g, dtype=torch.float64)
    small = torch.cat([torch.ones(1, n), 1e-4 * torch.randn(3, n, generator=g)]).double()
    half = torch.cat([1e-4 * torch.randn(1, n, generator=g),
                      torch.randn(3, n, generator=g)]).double()  # turns of nearly pi
    q = torch.cat([q, small, -small, half], 1)
    return q / q.norm(dim=0)


@pytest.mark.parametrize("dtype, rtol", [(torch.float32, 4e-7), (torch.float64, 1e-15)])
def test_rotation_vector_is_axis_times_angle(dtype, rtol):
    q = unit_quaternions(20000, seed=1)
    s = q[1:].norm(dim=0)
    angle = 2 * torch.atan2(s, q[0].abs()) * torch.sign(q[0])  # short way round
    expected = q[1:] / s * angle
    got = qt.to_rotation_vector(q.to(dtype)).double()
    err = (got - expected).norm(dim=0) / expected.norm(dim=0)
    assert float(err.max()) < rtol
    assert float(expected.norm(dim=0).max()) > 3.1  # rotations up to pi were seen


def test_rotation_vector_round_trips_through_the_quaternion():
    q = unit_quaternions(5000, seed=2)
    v = qt.to_rotation_vector(q)
    small = v.norm(dim=0) < 0.9  # h < 0.45, where from_rotation_vector's series is exact
    back = qt.from_rotation_vector(v[:, small])
    back = back * torch.sign(back[0] * q[0, small])
    torch.testing.assert_close(back, q[:, small], rtol=0, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_rotation_matrix_rotates_as_the_quaternion(dtype):
    q = unit_quaternions(3000, seed=3).to(dtype)
    v = torch.randn(3, q.shape[1], dtype=dtype)
    eps = torch.finfo(dtype).eps
    torch.testing.assert_close(qt.apply(qt.to_matrix(q), v), qt.rotate(q, v), rtol=0,
                               atol=20 * eps * float(v.abs().max()))


def test_align_to_x_turns_a_direction_onto_x():
    d = torch.randn(3, 4000, dtype=torch.float64) * 0.01
    d = d[:, d[0] > -0.9 * d.norm(dim=0)]  # away from the singular -x
    length = d.norm(dim=0)
    turned = qt.rotate(qt.align_to_x(d, length), d)
    torch.testing.assert_close(turned[0], length, rtol=1e-14, atol=0)
    assert float(turned[1:].abs().max()) < 1e-15


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_a_chord_exactly_along_minus_x_gives_a_finite_zero_rotation(dtype):
    """align_to_x's one singular direction (the link's b end exactly along -x of its a
    end: a voxel passing through the place of its padding cell) gives the zero quaternion;
    its rotation vector is the zero vector in both dtypes, not 0 / 0, so a masked link
    stays finite and its zero stiffness keeps it out of the forces."""
    d = torch.tensor([[-0.01, -1.0], [0.0, 0.0], [0.0, 0.0]], dtype=dtype)
    q = qt.align_to_x(d, d.norm(dim=0))
    assert torch.equal(q, torch.zeros_like(q))
    rotvec = qt.to_rotation_vector(q)
    assert torch.equal(rotvec, torch.zeros_like(rotvec))
