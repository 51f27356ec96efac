"""Unit quaternions and rotation vectors as tuples of component tensors.

A vector is ``(x, y, z)`` and a quaternion ``(w, x, y, z)``, each component a tensor of
one shape (or a broadcastable constant), so that every formula below is one scalar
formula applied elementwise: the arithmetic reads as it would in a per-voxel C++ loop.
Quaternions are Hamilton products; ``rotate(q, v)`` is q v q*, the active rotation of v
by q. Orientations map a voxel's local frame to the world.
"""

from __future__ import annotations

import torch

from torchsoft.types import Tensor

Vec = tuple[Tensor, Tensor, Tensor]
Quat = tuple[Tensor, Tensor, Tensor, Tensor]

TINY = 1e-30  # clamps square roots and divisions of exactly-zero lengths; safe in float32


def multiply(a: Quat, b: Quat) -> Quat:
    """The Hamilton product a b (rotate by b, then by a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def conjugate(q: Quat) -> Quat:
    w, x, y, z = q
    return (w, -x, -y, -z)


def rotate(q: Quat, v: Vec) -> Vec:
    """q v q* for a unit quaternion q: v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)."""
    w, qx, qy, qz = q
    vx, vy, vz = v
    tx = 2 * (qy * vz - qz * vy)  # t = 2 u x v
    ty = 2 * (qz * vx - qx * vz)
    tz = 2 * (qx * vy - qy * vx)
    return (vx + w * tx + (qy * tz - qz * ty),
            vy + w * ty + (qz * tx - qx * tz),
            vz + w * tz + (qx * ty - qy * tx))


def rotate_inverse(q: Quat, v: Vec) -> Vec:
    """q* v q: v expressed in the frame that q rotates to."""
    return rotate(conjugate(q), v)


def normalize(q: Quat) -> Quat:
    w, x, y, z = q
    inv = torch.rsqrt((w * w + x * x + y * y + z * z).clamp_min(TINY))
    return (w * inv, x * inv, y * inv, z * inv)


def to_rotation_vector(q: Quat) -> Vec:
    """The rotation vector (axis times angle in radians, |angle| <= pi) of a unit quaternion.

    q and -q are the same rotation; the sign with w >= 0 gives the short way round. The
    angle is 2 atan2(|u|, w), accurate for small and large angles alike.
    """
    w, x, y, z = q
    sign = torch.where(w < 0, -1.0, 1.0).to(w.dtype)
    w = w * sign
    s = torch.sqrt((x * x + y * y + z * z).clamp_min(TINY))
    factor = sign * 2 * torch.atan2(s, w) / s
    return (x * factor, y * factor, z * factor)


def from_rotation_vector(v: Vec) -> Quat:
    """The unit quaternion of a rotation vector v: (cos |v|/2, sin(|v|/2) v/|v|)."""
    vx, vy, vz = v
    half = 0.5 * torch.sqrt(vx * vx + vy * vy + vz * vz)
    s = 0.5 * torch.sinc(half / torch.pi)  # sin(half) / |v|, exact at 0
    return (torch.cos(half), vx * s, vy * s, vz * s)


def align_to_x(c: Vec) -> Quat:
    """The shortest rotation taking the unit vector c onto +x: normalized (1 + c.x, c x x).

    This half-way form needs no division by a small angle; it is singular only for c = -x.
    """
    cx, cy, cz = c
    return normalize((1 + cx, torch.zeros_like(cx), cz, -cy))
