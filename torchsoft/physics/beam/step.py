"""One explicit step of the beam model, as pure tensor functions.

The order of operations is Voxelyze's (CVoxelyze::doTimeStep, CVX_Voxel::timeStep):

1. actuation: each voxel's rest-size factor s = 1 + a sin(2 pi (f t + phase));
2. links: forces and moments from the positions and orientations at the start of the
   step (links.py), with the volumetric stress from the previous step's strains
   (volume.py);
3. self-collision: contact forces between nearby voxels that are not close in the
   lattice (collision.py);
4. per voxel, translation: F = links + collisions + m g - c_g v, then the floor
   (penetration spring, normal damping, static/kinetic friction), then
   v += F dt / m and x += v dt (semi-implicit Euler), and the static-friction latch;
5. per voxel, rotation: M = links - c_g,rot w; w += M dt / I;
   q <- quat(w dt) q, normalized.

VX1 (voxcad-code-2014, SimConfig.voxelyze 'vx1', CVXS_Voxel::EulerStep) differs in three
places of this step, each a behaviour of the preset (physics/preset.py) that the step
reads: the floor friction (``floor_friction`` 'vx1': ``translate_vx1``), the rotation
(``rotation`` 'first_order': w <- (w + M dt / I)(1 - 10 c_g,rot dt / I), then q <- q +
(dt/2) (0, w) q, normalized), and the actuation, which it updates at the end of a step
from that step's start time, so a step's links see the size factor of the step before
(``actuation_lag``; model.py shifts the clock).

Every quantity is per voxel ([X+1, Y+1, Z+1, B] cells, batch innermost) or per link
([3, X, Y, Z, B]); nothing branches on the data, so each line maps to one loop of a
fused kernel.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import torch

from torchsoft.physics import world as wd
from torchsoft.physics.beam import quaternion as qt
from torchsoft.physics.beam import volume
from torchsoft.physics.beam.body import BeamBody, own
from torchsoft.physics.beam.links import LinkHistory, LinkTerms, link_forces, rest_history
from torchsoft.physics.config import SimConfig
from torchsoft.types import Tensor


@dataclasses.dataclass(frozen=True, slots=True)
class BeamState:
    """The dynamic state of B robots.

    Attributes:
        x: [3, X+1, Y+1, Z+1, B] voxel centres, metres.
        v: [3, X+1, Y+1, Z+1, B] velocities, m/s.
        q: [4, X+1, Y+1, Z+1, B] orientations (w, x, y, z), local -> world.
        w: [3, X+1, Y+1, Z+1, B] angular velocities, rad/s (world frame).
        static: [X+1, Y+1, Z+1, B] bool, voxels held by static floor friction.
        history: each link's deformation at the previous step (for its damping).
        neural: the voxels' networks (physics/beam/neural.py NeuralState), or None for the
            phase controller; BeamModel.advance carries it from step to step.
    """

    x: Tensor
    v: Tensor
    q: Tensor
    w: Tensor
    static: Tensor
    history: LinkHistory
    neural: Any = None


def rest_state(body: BeamBody) -> BeamState:
    """Every voxel at rest, unrotated, in static contact (as Voxelyze starts)."""
    q = torch.zeros((4, *body.present.shape), dtype=body.rest_x.dtype, device=body.rest_x.device)
    q[0] = 1.0
    return BeamState(x=body.rest_x.clone(), v=torch.zeros_like(body.rest_x), q=q,
                     w=torch.zeros_like(body.rest_x), static=body.present.clone(),
                     history=rest_history(body))


MIN_SIZE = 0.1  # the smallest size factor (Voxelyze's MIN_TEMP_FACTOR)


def actuation_scale(body: BeamBody, sin_cycle: Tensor, cos_cycle: Tensor,
                    actuating: Tensor) -> Tensor:
    """[X+1, Y+1, Z+1, B] rest-size factor s = 1 + a sin(2 pi (f t + phase)) per voxel,
    at least MIN_SIZE.

    Args:
        sin_cycle, cos_cycle: [B] sin and cos of 2 pi f t.
        actuating: [B] 1.0 after the settle, 0.0 during it.
    """
    wave = body.sin_phase * cos_cycle + body.cos_phase * sin_cycle
    return (1.0 + body.actuation * actuating * wave).clamp_min(MIN_SIZE)


def gather_links(body: BeamBody, f_a: Tensor, m_a: Tensor, f_b: Tensor,
                 m_b: Tensor) -> tuple[Tensor, Tensor]:
    """Sum link forces and moments ([3, 3, X, Y, Z, B]) onto the voxels, link axes x, y, z
    in turn: each voxel gets the b-end of its -axis link, then the a-end of its own link.
    (The native kernel adds each row of links as it goes, in this order.)

    Returns:
        force, moment: [3, X+1, Y+1, Z+1, B].
    """
    X, Y, Z = body.grid
    both = torch.zeros((2, *body.rest_x.shape), dtype=f_a.dtype, device=f_a.device)
    on_a = torch.stack([f_a, m_a])  # [2, 3, 3, X, Y, Z, B]
    on_b = torch.stack([f_b, m_b])
    for axis, index in enumerate(((slice(1, X + 1), slice(0, Y), slice(0, Z)),
                                  (slice(0, X), slice(1, Y + 1), slice(0, Z)),
                                  (slice(0, X), slice(0, Y), slice(1, Z + 1)))):
        both[(slice(None), slice(None)) + index] += on_b[:, :, axis]
        own(both, body.grid).add_(on_a[:, :, axis])
    return both[0], both[1]


StepFn = Callable[..., BeamState]


def make_step(body: BeamBody, cfg: SimConfig) -> StepFn:
    """The step function of one batch; static settings are closed over."""
    L = cfg.voxel_size
    m = cfg.density * L**3
    inertia = m * L * L / 6.0
    terms = LinkTerms.of(L, cfg.poisson_ratio)
    nu = volume.poisson_ratio(cfg)
    mu_s, mu_d = cfg.static_friction, cfg.kinetic_friction
    floor = cfg.floor
    preset = cfg.preset
    strain_over_length = preset.strain_over_length
    first_order = preset.rotation == "first_order"
    spin_decay = preset.spin_decay / inertia  # VX1's: 10 c_g,rot dt / I off w per step
    dev, dtype = body.rest_x.device, body.rest_x.dtype
    gravity = torch.tensor(cfg.gravity, dtype=dtype, device=dev).view(3, 1, 1, 1, 1) * m

    def step(state: BeamState, sin_cycle: Tensor, cos_cycle: Tensor, actuating: Tensor,
             dt: Tensor, contact: Callable[[Tensor, Tensor, Tensor], Tensor] | None = None,
             size: Tensor | None = None) -> BeamState:
        if size is None:  # the phase controller; the neural one passes its sizes
            size = actuation_scale(body, sin_cycle, cos_cycle, actuating)
        f_a, m_a, f_b, m_b, history, _ = link_forces(body, terms, state.x, state.q, size,
                                                     state.history, L, nu,
                                                     strain_over_length)
        force, moment = gather_links(body, f_a, m_a, f_b, m_b)
        if contact is not None:
            force = force + contact(state.x, state.v, size)
        force = force + gravity - body.global_c * state.v
        v, x, static = move(body, state, force, size, dt)
        if first_order:
            w = (state.w + (dt * body.movable / inertia) * moment) * (
                1.0 - spin_decay * (body.global_c_rot * dt))
            half = (0.5 * dt) * w  # q + (dt/2) (0, w) q, as CQuat's product, then normalized
            turn = qt.multiply(torch.cat([torch.zeros_like(half[:1]), half]), state.q)
            return BeamState(x=x, v=v, q=qt.normalize(state.q + turn), w=w, static=static,
                             history=history)
        moment = moment - body.global_c_rot * state.w
        w = state.w + (dt * body.movable / inertia) * moment
        q = qt.normalize(qt.multiply(qt.from_rotation_vector(w * dt), state.q))
        return BeamState(x=x, v=v, q=q, w=w, static=static, history=history)

    def free_flight(body: BeamBody, state: BeamState, force: Tensor, size: Tensor,
                    dt: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The translational update without a floor (either Voxelyze)."""
        step_dt = dt * body.movable  # [X+1, Y+1, Z+1, B]; 0 for clamped and empty voxels
        v = state.v + (step_dt / m) * force
        return v, state.x + step_dt * v, state.static

    def translate_vx1(body: BeamBody, state: BeamState, force: Tensor, size: Tensor,
                      dt: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """VX1's floor and translational update (CVXS_Voxel::CalcFloorEffect, EulerStep).

        A voxel in contact (penetration > 0) at exactly zero horizontal velocity is held
        (no horizontal force) while |F_xy| < mu_s N, and otherwise feels no friction at
        all; a moving one feels mu_d N against its velocity unless mu_d N dt >= m |v|,
        when its horizontal momentum is zeroed and it is held.
        """
        fx, fy, fz = force.unbind(0)
        vx, vy, vz = state.v.unbind(0)
        step_dt = dt * body.movable
        depth = 0.5 * L * size - state.x[2]
        touching = (depth > 0) & body.present
        normal = body.floor_k * depth
        fz = fz + torch.where(touching, normal - body.floor_c * vz, 0.0)
        at_rest = (vx == 0) & (vy == 0)
        lim = mu_s * normal
        held = touching & at_rest & (fx * fx + fy * fy < lim * lim)
        speed = qt.sqrt(vx * vx + vy * vy)
        drag = mu_d * normal
        stops = touching & ~at_rest & ~(drag * dt < m * speed)
        sliding = touching & ~at_rest & ~stops
        kinetic = torch.where(sliding, drag / speed.clamp_min(qt.TINY), 0.0)
        static = held | stops
        fx = torch.where(static, 0.0, fx - kinetic * vx)
        fy = torch.where(static, 0.0, fy - kinetic * vy)
        ax = step_dt / m
        vx = torch.where(static, 0.0, vx) + ax * fx
        vy = torch.where(static, 0.0, vy) + ax * fy
        v = torch.stack([vx, vy, vz + ax * fz])
        return v, state.x + step_dt * v, static

    def translate(body: BeamBody, state: BeamState, force: Tensor, size: Tensor,
                  dt: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Floor contact and friction, then the translational update (CVX_Voxel::floorForce
        and timeStep): returns the new velocity, position and static-friction latch."""
        fx, fy, fz = force.unbind(0)
        vx, vy, vz = state.v.unbind(0)
        step_dt = dt * body.movable  # [X+1, Y+1, Z+1, B]; 0 for clamped and empty voxels
        depth = 0.5 * L * size - state.x[2]  # penetration of the voxel's floor envelope
        touching = (depth >= 0) & body.present
        normal = body.floor_k * depth
        fz = fz + torch.where(touching, normal - body.floor_c * vz, 0.0)
        # Static friction breaks when the horizontal force exceeds mu_s N; a voxel that was
        # sliding feels kinetic friction mu_d N against its horizontal velocity.
        breaks = fx * fx + fy * fy > (mu_s * normal) * (mu_s * normal)
        was_static = state.static & touching
        static = was_static & ~breaks
        sliding = touching & ~was_static
        speed = qt.sqrt(vx * vx + vy * vy)
        kinetic = torch.where(sliding & (speed > 0), mu_d * normal / speed.clamp_min(qt.TINY),
                              0.0)
        fric_x, fric_y = -kinetic * vx, -kinetic * vy
        fx, fy = fx + fric_x, fy + fric_y
        ax = step_dt / m
        vx, vy, vz = vx + ax * fx, vy + ax * fy, vz + ax * fz
        # A sliding voxel whose friction would reverse it this step comes to rest: the
        # work-energy test of Voxelyze, in velocities.
        work = (fric_x * vx + fric_y * vy) * step_dt
        stops = 0.5 * m * (vx * vx + vy * vy) + work <= 0
        static = touching & (static | stops)
        vx = torch.where(static, 0.0, vx)
        vy = torch.where(static, 0.0, vy)
        v = torch.stack([vx, vy, vz])
        return v, state.x + step_dt * v, static

    world, rule = cfg.world, preset.floor_friction

    def translate_ground(body: BeamBody, state: BeamState, force: Tensor, size: Tensor,
                         dt: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Contact and friction along the ground's normal (physics/world.py), then the
        translational update: the preset's friction rule ('vx1', 'vx2' or 'stick_slip')
        in the ground's tangent plane. The normal force N = k depth, with damping on the
        normal velocity; the friction acts on the tangential force F_t and velocity v_t.

        'stick_slip' (Coulomb with a memory of static contact): a voxel in static contact
        stays so while |F_t| <= mu_s N, and so does one that touches at rest; otherwise it
        slides, feeling mu_d N against v_t (against F_t when v_t = 0), and it sticks when
        that friction would reverse v_t within the step while |F_t| <= mu_s N. Its N is
        the larger of the spring's k depth and the load pressing the voxel in.

        Under 'vx2' and 'stick_slip' a voxel held at the last step has v_t = 0 exactly: on a
        tilted plane the projection of its velocity leaves rounding noise, which would
        point the kinetic friction of the step it breaks free in a random direction.
        ('vx1' keeps VX1's own test, v_t == 0, which that noise fails: its blocks slide.)
        """
        depth, nx, ny, nz = wd.ground(world, state.x, (0.5 * L) * size, L)
        touching = (depth > 0 if rule == "vx1" else depth >= 0) & body.present
        normal = body.floor_k * depth
        vx, vy, vz = state.v.unbind(0)
        vn = (vx * nx + vy * ny) + vz * nz
        push = torch.where(touching, normal - body.floor_c * vn, 0.0)
        fx, fy, fz = force.unbind(0)
        load = -((fx * nx + fy * ny) + fz * nz)  # what presses the voxel into the ground
        fx, fy, fz = fx + push * nx, fy + push * ny, fz + push * nz
        fn = (fx * nx + fy * ny) + fz * nz
        tx, ty, tz = fx - fn * nx, fy - fn * ny, fz - fn * nz  # F_t
        ux, uy, uz = vx - vn * nx, vy - vn * ny, vz - vn * nz  # v_t
        if rule != "vx1":  # held at the last step: v_t is 0, not the rounding of the
            rest = state.static & touching  # projection onto a tilted plane
            ux, uy, uz = (torch.where(rest, 0.0, u) for u in (ux, uy, uz))
        ft2 = (tx * tx + ty * ty) + tz * tz
        vt2 = (ux * ux + uy * uy) + uz * uz
        speed = qt.sqrt(vt2)
        lim = mu_s * normal
        step_dt = dt * body.movable
        ax = step_dt / m
        if rule == "vx1":  # translate_vx1 in the tangent plane
            at_rest = vt2 == 0
            held = touching & at_rest & (ft2 < lim * lim)
            drag = mu_d * normal
            stops = touching & ~at_rest & ~(drag * dt < m * speed)
            sliding = touching & ~at_rest & ~stops
            kinetic = torch.where(sliding, drag / speed.clamp_min(qt.TINY), 0.0)
            static = held | stops
            keep = (~static).to(fx.dtype)
            tx, ty, tz = (tx - kinetic * ux) * keep, (ty - kinetic * uy) * keep, (
                tz - kinetic * uz) * keep
            ux, uy, uz = ux * keep, uy * keep, uz * keep
        elif rule == "vx2":  # translate in the tangent plane
            breaks = ft2 > lim * lim
            was_static = state.static & touching
            sliding = touching & ~was_static
            kinetic = torch.where(sliding & (speed > 0),
                                  mu_d * normal / speed.clamp_min(qt.TINY), 0.0)
            rx, ry, rz = -kinetic * ux, -kinetic * uy, -kinetic * uz
            tx, ty, tz = tx + rx, ty + ry, tz + rz
            wx, wy, wz = ux + ax * tx, uy + ax * ty, uz + ax * tz  # v_t after the step
            work = ((rx * wx + ry * wy) + rz * wz) * step_dt
            stops = 0.5 * m * ((wx * wx + wy * wy) + wz * wz) + work <= 0
            static = touching & ((was_static & ~breaks) | stops)
            keep = (~static).to(fx.dtype)
            vn = vn + ax * fn
            v = torch.stack([vn * nx + wx * keep, vn * ny + wy * keep, vn * nz + wz * keep])
            return v, state.x + step_dt * v, static
        else:  # 'stick_slip'
            # The friction's normal force: the contact spring's, or the load pressing the
            # voxel in when larger, as a rigid contact bears it from its first step (the
            # spring takes a few steps to build up, and a block on a slope slid meanwhile).
            bearing = torch.maximum(normal, load)
            lim = mu_s * bearing
            fits = ft2 <= lim * lim
            stuck = touching & fits & ((state.static & touching) | (vt2 == 0))
            sliding = touching & ~stuck
            pull = qt.sqrt(ft2)
            along = torch.where(speed > 0, speed, pull).clamp_min(qt.TINY)
            kinetic = torch.where(sliding & ((speed > 0) | (pull > 0)), mu_d * bearing / along,
                                  0.0)
            moving = speed > 0
            rx = -kinetic * torch.where(moving, ux, tx)
            ry = -kinetic * torch.where(moving, uy, ty)
            rz = -kinetic * torch.where(moving, uz, tz)
            wx, wy, wz = ux + ax * (tx + rx), uy + ax * (ty + ry), uz + ax * (tz + rz)
            reverses = sliding & moving & (((wx * ux + wy * uy) + wz * uz) <= 0)
            static = stuck | (reverses & fits)
            keep = (~static).to(fx.dtype)
            vn = vn + ax * fn
            v = torch.stack([vn * nx + wx * keep, vn * ny + wy * keep, vn * nz + wz * keep])
            return v, state.x + step_dt * v, static
        vn = vn + ax * fn
        v = torch.stack([vn * nx + ux + ax * tx, vn * ny + uy + ax * ty, vn * nz + uz + ax * tz])
        return v, state.x + step_dt * v, static

    # the translational update: the preset's floor friction on the flat floor (its own
    # code, bit for bit the paper's), along the ground's normal otherwise, or no floor
    if not floor:
        move = free_flight
    elif world.flat and rule in ("vx1", "vx2"):
        move = {"vx1": translate_vx1, "vx2": translate}[rule]
    else:
        move = translate_ground
    return step
