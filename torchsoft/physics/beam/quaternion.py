"""Unit quaternions and rotation vectors on stacked component tensors.

A vector is a tensor ``[3, ...]`` (x, y, z) and a quaternion ``[4, ...]`` (w, x, y, z),
the components on the first axis, so that each formula below is one scalar formula
applied elementwise (a cross product is the usual three lines of a C++ loop).
Quaternions are Hamilton products; ``rotate(q, v)`` is q v q*, the active rotation of v
by q. Orientations map a voxel's local frame to the world. Only +, -, *, / and sqrt are
used (all correctly rounded), so a voxel's arithmetic is the same in every SIMD lane and
a robot's result does not depend on its place in the batch.
"""

from __future__ import annotations

import torch

from torchsoft.exact import ATAN, ATAN_F32, COS, SINC, series, sqrt  # noqa: F401 (qt.sqrt)
from torchsoft.types import Tensor

TINY = 1e-30  # clamps square roots and divisions of exactly-zero lengths; safe in float32


def cross(a: Tensor, b: Tensor) -> Tensor:
    """a x b for [3, ...] vectors (broadcasting)."""
    return torch.stack([a[1] * b[2] - a[2] * b[1],
                        a[2] * b[0] - a[0] * b[2],
                        a[0] * b[1] - a[1] * b[0]])


def dot(a: Tensor, b: Tensor) -> Tensor:
    """a . b for [3, ...] vectors: [...]."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def multiply(a: Tensor, b: Tensor) -> Tensor:
    """The Hamilton product a b (rotate by b, then by a): (aw bw - u.v, aw v + bw u + u x v)."""
    u, v = a[1:], b[1:]
    w = a[0] * b[0] - dot(u, v)
    return torch.cat([w.unsqueeze(0), a[0] * v + b[0] * u + cross(u, v)])


def conjugate(q: Tensor) -> Tensor:
    return torch.cat([q[:1], -q[1:]])


def rotate(q: Tensor, v: Tensor) -> Tensor:
    """q v q* for a unit quaternion q: v + w t + u x t, with t = 2 u x v."""
    u = q[1:]
    t = 2 * cross(u, v)
    return v + q[0] * t + cross(u, t)


def rotate_inverse(q: Tensor, v: Tensor) -> Tensor:
    """q* v q: v expressed in the frame that q rotates to (v - w t + u x t, t = 2 u x v)."""
    u = q[1:]
    t = 2 * cross(u, v)
    return v - q[0] * t + cross(u, t)


def normalize(q: Tensor) -> Tensor:
    """q / |q|, as the kernel: 1 / sqrt of ((w^2 + x^2) + y^2) + z^2."""
    n2 = ((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]
    return q * (1 / sqrt(n2.clamp_min(TINY)))




def to_rotation_vector(q: Tensor) -> Tensor:
    """The rotation vector (axis times angle in radians, |angle| <= pi) of a unit quaternion.

    q and -q are the same rotation; the sign of w picks the short way round. The half
    angle phi = atan2(|u|, |w|) is found with only +, *, / and sqrt (so every element,
    wherever it lies in a vectorised loop, rounds the same way), by half-angle steps
    tan(a/2) = tan a / (1 + sqrt(1 + tan^2 a)) down to a range where a short series of
    atan is exact to the dtype, and the factor 2 phi / |u| is formed without dividing
    by |u|:

    - float32: tan(phi/2) = |u| / (1 + |w|) (q taken as unit), one step to
      t = tan(phi/4) <= tan(pi/8), whose 1 + sqrt(1 + tan^2) is then 1 + sqrt(2 / (1 + |w|)),
      and atan's float32 polynomial there (relative error 3e-7): one square root and one
      division.
    - float64: tan(phi/2) = |u| / (|q| + |w|), two steps to t = tan(phi/8) <= 0.199,
      and 11 terms of atan's series.
    """
    u = q[1:]
    w = q[0].abs()
    s2 = dot(u, u)
    if q.dtype == torch.float32:
        a = 1 + w
        # (1 + w)(1 + sqrt(1 + s2 / (1 + w)^2)) = (1 + w) + sqrt(2 (1 + w)) for |q| = 1
        inv = 1 / (a + sqrt(2 * a))  # tan(phi / 4) / |u|
        factor = 8 * series(s2 * inv * inv, ATAN_F32) * inv
        return u * torch.copysign(factor, q[0])
    # r + w >= 1 for a unit q; clamped, a zero q (the chord alignment of a link whose b end
    # lies exactly along -x of its a end) gives the zero vector, as in float32, not 0 / 0
    rw = (sqrt(s2 + w * w) + w).clamp_min(TINY)
    t1 = sqrt(s2) / rw  # tan(phi / 2)
    g1 = 1 + sqrt(1 + t1 * t1)
    t2 = t1 / g1  # tan(phi / 4)
    g2 = 1 + sqrt(1 + t2 * t2)
    t3 = t2 / g2  # tan(phi / 8)
    factor = 16 * series(t3 * t3, ATAN) / (rw * g1 * g2)
    return u * torch.copysign(factor, q[0])


def to_matrix(q: Tensor) -> Tensor:
    """The rotation matrix [3, 3, ...] (row, column) of a unit quaternion [4, ...]."""
    w, x, y, z = q
    x2, y2, z2 = 2 * x, 2 * y, 2 * z
    xx, yy, zz = x * x2, y * y2, z * z2
    xy, xz, yz = x * y2, x * z2, y * z2
    wx, wy, wz = w * x2, w * y2, w * z2
    return torch.stack([torch.stack([1 - (yy + zz), xy - wz, xz + wy]),
                        torch.stack([xy + wz, 1 - (xx + zz), yz - wx]),
                        torch.stack([xz - wy, yz + wx, 1 - (xx + yy)])])


def apply(matrix: Tensor, v: Tensor) -> Tensor:
    """matrix v for a [3, 3, ...] matrix and [3, ...] vectors (broadcasting)."""
    return torch.stack([(matrix[r, 0] * v[0] + matrix[r, 1] * v[1]) + matrix[r, 2] * v[2]
                        for r in range(3)])


def from_rotation_vector(v: Tensor) -> Tensor:
    """The unit quaternion of a rotation vector v: (cos h, sin(h) v / |v|), h = |v| / 2.

    By the series of cos h and sin(h)/h to h^12: exact to float64 for h < 0.5 (a turn of a
    radian in one step, far beyond any stable motion), and no transcendental functions.
    """
    h2 = 0.25 * dot(v, v)
    return torch.cat([series(h2, COS).unsqueeze(0), v * (0.5 * series(h2, SINC))])


def align_to_x(d: Tensor, length: Tensor) -> Tensor:
    """The shortest rotation taking the direction of d (of the given length) onto +x:
    normalized (|d| + d.x, d x x), the half-way form, which needs no division by a small
    angle and no unit vector first; it is singular only for d along -x.
    """
    return normalize(torch.stack([length + d[0], torch.zeros_like(d[0]), d[2], -d[1]]))
