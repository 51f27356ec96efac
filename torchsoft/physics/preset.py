"""The beam model's presets: which Voxelyze it follows, as data.

The paper's simulator (VX1, voxcad-code-2014) and the Voxelyze library (VX2, Hiller &
Lipson 2014) differ in a handful of behaviours; docs/physics.md lists each, with the
source lines they come from. A :class:`Preset` names every one of them, and the model's
code reads those names (``cfg.preset.floor_friction``), never which Voxelyze it is. A
new behaviour (a friction model, a kind of ground) is a new field with its allowed
values, not another flag. ``SimConfig.voxelyze`` ('vx1' or 'vx2') picks the preset.
"""

from __future__ import annotations

import dataclasses

# Allowed values of the named behaviours, each documented on Preset.
FLOOR_FRICTIONS = ("vx1", "vx2", "stick_slip")
TIME_STEPS = ("e_l", "e_hat")
ROTATIONS = ("first_order", "exact")
COLLISIONS = ("series_undamped", "damped")


@dataclasses.dataclass(frozen=True, slots=True)
class Preset:
    """The behaviours in which the beam model follows one Voxelyze or the other.

    Fields:
        name: 'vx1' or 'vx2'.
        actuation_lag: steps by which a step's muscle sizes lag its time. VX1 sets them
            at the end of the step before, from that step's start time (1); VX2 at the
            step (0).
        strain_over_length: the axial strain of a link over the original length L (VX1),
            rather than over the rest length of its actuated voxels (VX2).
        time_step: the stability limit's stiffness: 'e_l' (E L over m, VX1) or 'e_hat'
            (E_hat L, Voxelyze's Poisson stiffening, VX2).
        rotation: 'first_order': w <- (w + M dt / I)(1 - spin_decay c dt / I) and
            q <- q + (dt / 2)(0, w) q, normalized (VX1); 'exact': the damping moment
            -c w, then the rotation by w dt as a quaternion (VX2).
        spin_decay: the factor of VX1's rotational damping (spin_decay c_g,rot dt / I
            off w a step: 10); 0 with rotation 'exact', which damps by -c w instead.
        floor_friction: 'vx1': a voxel in contact is held only at exactly zero
            horizontal velocity while |F_xy| < mu_s N, else it slides with mu_d N unless
            that stops it within the step; contact is a penetration > 0.
            'vx2': a static voxel stays so until |F_xy| > mu_s N, a sliding one feels
            mu_d N and becomes static when the friction's work would reverse it; contact
            is a penetration >= 0.
            'stick_slip': Coulomb friction that remembers static contact: a static voxel
            (or one touching at rest) stays so while |F_t| <= mu_s N; a sliding one feels
            mu_d N and sticks when that would reverse it within the step while
            |F_t| <= mu_s N (neither Voxelyze's; SimConfig.friction picks it; it holds a
            block on a slope as Coulomb does, physics/beam/step.py translate_ground).
        contact_envelope: the self-collision contact radius per unit actuated size, in L
            (0.75 VX1, 0.625 VX2).
        link_exclusion_depth: voxels joined by at most this many links never collide
            (3 VX1, 5 VX2).
        collision: 'series_undamped': stiffness E L of the pair's series modulus, no
            damping (VX1); 'damped': springs 2 E L in series with the floor's damping
            ratio (VX2).
        volumetric_stress: whether the preset has Voxelyze's volumetric (Poisson) stress
            to turn on (SimConfig.volumetric); VX1 has none.
        neural_floor_grip: the closed-loop (neural) simulator's floor holds what it
            touches (VX1's neural variant, physics/beam/neural.py).
        neural_settle_equilibrium: that simulator's settle runs in Voxelyze's
            equilibrium mode (kinetic energy peaks zero the velocities).
    """

    name: str
    actuation_lag: int
    strain_over_length: bool
    time_step: str
    rotation: str
    spin_decay: float
    floor_friction: str
    contact_envelope: float
    link_exclusion_depth: int
    collision: str
    volumetric_stress: bool
    neural_floor_grip: bool
    neural_settle_equilibrium: bool

    def __post_init__(self) -> None:
        for field, allowed in (("time_step", TIME_STEPS), ("rotation", ROTATIONS),
                               ("floor_friction", FLOOR_FRICTIONS),
                               ("collision", COLLISIONS)):
            value = getattr(self, field)
            if value not in allowed:
                raise ValueError(f"preset {self.name!r}: {field} must be one of "
                                 f"{list(allowed)}, got {value!r}")
        if self.actuation_lag not in (0, 1):
            raise ValueError(f"preset {self.name!r}: actuation_lag must be 0 or 1, got "
                             f"{self.actuation_lag!r}")


VX1 = Preset(
    name="vx1", actuation_lag=1, strain_over_length=True, time_step="e_l",
    rotation="first_order", spin_decay=10.0, floor_friction="vx1", contact_envelope=0.75,
    link_exclusion_depth=3, collision="series_undamped", volumetric_stress=False,
    neural_floor_grip=True, neural_settle_equilibrium=True)
VX2 = Preset(
    name="vx2", actuation_lag=0, strain_over_length=False, time_step="e_hat",
    rotation="exact", spin_decay=0.0, floor_friction="vx2", contact_envelope=0.625,
    link_exclusion_depth=5, collision="damped", volumetric_stress=True,
    neural_floor_grip=False, neural_settle_equilibrium=False)
PRESETS = {p.name: p for p in (VX1, VX2)}
