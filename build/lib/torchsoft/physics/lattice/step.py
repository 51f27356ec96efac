"""One explicit step of the corner-node lattice, as pure tensor functions.

The step reads like the physics: actuation sets spring rest lengths, springs and
dashpots push the nodes, the floor pushes back, gravity and global damping act on
every node, then one semi-implicit (symplectic) Euler update, v first and x with the
new v. Coulomb friction is applied as a velocity-level impulse bounded by mu * N * dt,
which gives exact stick/slip: a node at rest stays put while the tangential impulse
it needs is below mu_s * N * dt, and a sliding node loses mu_d * N * dt / m of speed
per step until it stops.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from torchsoft.physics.config import SimConfig
from torchsoft.physics.lattice.lattice import DIRECTION_LENGTHS, Lattice, spring_slices, spring_sums
from torchsoft.types import Tensor

StepFn = Callable[[Lattice, Tensor, Tensor, Tensor, Tensor, Tensor, Tensor],
                  tuple[Tensor, Tensor]]


def actuation_scale(lat: Lattice, sin_cycle: Tensor, cos_cycle: Tensor,
                    actuating: Tensor) -> Tensor:
    """[X, Y, Z, B] linear size factor s = 1 + a sin(2 pi (f t + phase)) of each voxel.

    The sine is expanded as sin(2 pi ft) cos(2 pi phase) + cos(2 pi ft) sin(2 pi phase),
    so a step needs two sines per robot, not one per voxel.

    Args:
        sin_cycle, cos_cycle: [B] sin and cos of 2 pi f t.
        actuating: [B] 1.0 after the settle, 0.0 during it.
    """
    wave = lat.sin_phase * cos_cycle + lat.cos_phase * sin_cycle
    return 1.0 + lat.actuation * actuating * wave


def make_step(grid: tuple[int, int, int], cfg: SimConfig) -> StepFn:
    """Build the step function for one grid; static settings are closed over."""
    slices = spring_slices(grid)
    L = cfg.voxel_size
    rest = [L * length for length in DIRECTION_LENGTHS]
    tiny = (1e-6 * L) ** 2
    gx, gy, gz = cfg.gravity
    mu_s, mu_d = cfg.static_friction, cfg.kinetic_friction
    floor = cfg.floor
    full = (slice(None),)
    gravity_of: dict[tuple[torch.dtype, torch.device], Tensor] = {}  # made once, not per step

    def spring_forces(lat: Lattice, x: Tensor, v: Tensor, scale: Tensor) -> Tensor:
        """[3, NX, NY, NZ, B] force of every spring and axial dashpot on the nodes."""
        k_all = spring_sums(lat.cell_k)
        c_all = spring_sums(lat.cell_c)
        ks_all = spring_sums(lat.cell_k * scale)  # sum_v k_v s_v: k-weighted rest length
        force = torch.zeros_like(x)
        for (a, b), k, c, ks, r in zip(slices, k_all, c_all, ks_all, rest, strict=True):
            a, b = full + a, full + b
            dx = x[b] - x[a]  # [3, ..., B]
            dv = v[b] - v[a]
            inv_len = torch.rsqrt((dx * dx).sum(0).clamp_min(tiny))
            rate = (dx * dv).sum(0) * inv_len  # extension rate along the spring
            # k (|dx| - rest) / |dx| + c * rate / |dx|, with rest = r * ks / k
            coef = k - (r * ks - c * rate) * inv_len
            f = coef * dx
            force[a] += f
            force[b] -= f
        return force

    def step(lat: Lattice, x: Tensor, v: Tensor, sin_cycle: Tensor, cos_cycle: Tensor,
             actuating: Tensor, dt: Tensor) -> tuple[Tensor, Tensor]:
        scale = actuation_scale(lat, sin_cycle, cos_cycle, actuating)
        force = spring_forces(lat, x, v, scale) - lat.global_c * v
        if floor:
            depth = torch.relu(-x[2])
            normal = torch.relu(lat.contact_k * depth - lat.contact_c * v[2]) * (depth > 0)
            zero = torch.zeros_like(normal)
            force = force + torch.stack([zero, zero, normal])
        gravity = gravity_of.get((x.dtype, x.device))
        if gravity is None:
            gravity = torch.tensor([gx, gy, gz], dtype=x.dtype, device=x.device).view(3, 1, 1, 1, 1)
            gravity_of[(x.dtype, x.device)] = gravity
        v_new = v + dt * (force * lat.inv_mass + gravity * lat.movable)
        if floor:
            v_new = friction(x, v_new, normal, lat.inv_mass, dt, mu_s, mu_d)
        return x + dt * v_new, v_new

    return step


def friction(x: Tensor, v_new: Tensor, normal: Tensor, inv_mass: Tensor, dt: Tensor,
             mu_s: float, mu_d: float) -> Tensor:
    """Coulomb friction on the floor as a bounded tangential impulse.

    The normal impulse of a step (per unit mass, a speed) is the larger of the floor's
    penalty impulse N dt / m and the impulse that stops the node's approach, -v_z, for
    nodes that end the step on or below the floor. The second term matters at first
    contact, before the penalty spring has built up: a rigid floor would already push.
    A node sticks when static friction can stop its tangential motion within the step;
    otherwise it slides and kinetic friction removes mu_d times the normal impulse.

    Args:
        x: [3, NX, NY, NZ, B] positions at the start of the step.
        v_new: [3, NX, NY, NZ, B] velocity after all other forces.
        normal: [NX, NY, NZ, B] floor normal force, N.
    """
    touching = (x[2] + dt * v_new[2] <= 0) & (inv_mass > 0)
    impulse = torch.maximum(normal * dt * inv_mass, torch.relu(-v_new[2])) * touching
    speed = torch.sqrt(v_new[0] * v_new[0] + v_new[1] * v_new[1])
    slide = 1.0 - mu_d * impulse / speed.clamp_min(1e-30)
    keep = torch.where(speed <= mu_s * impulse, 0.0, slide)
    return torch.stack([v_new[0] * keep, v_new[1] * keep, v_new[2]])
