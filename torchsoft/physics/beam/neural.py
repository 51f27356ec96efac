"""The closed-loop controller inside the beam model: every voxel's network on the cells.

The formulas are torchsoft.control.neural's; this module lays them out on the beam
model's padded cells ([X+1, Y+1, Z+1, B], batch innermost) and fixes the order of events
in a step, the paper's neural simulator's (VX_Sim::TimeStep and Integrate,
CVXS_Voxel::EulerStep of voxcad-code-2014_neuralNet):

1. the step's rest-size factors are s = 1 + a out, from the outputs the networks left
   at the end of the step before (1 at t = 0; a = amplitude on muscle, 0 elsewhere);
2. the links, contacts and voxels advance (physics/beam/step.py);
3. then, for a robot whose network is due (t - t_last >= T / 5, t = k dt the step's
   start time), every voxel updates its network with the CPG sin(2 pi frac(f t)), its
   touch sensor (the voxel's floor envelope penetrated at its new position,
   0.5 L s - z > 0, as the floor force tests it) and the mean of its bonded (face-linked)
   neighbours' outputs before this update; t_last <- t.

   So a voxel's output drives its size from the step after the update on, as VX1's
   actuation lags its clock by one step.
4. Under the VX1 preset (its neural_settle_equilibrium), the settle runs in Voxelyze's
   equilibrium mode, as the neural simulator's TimeStep turns it on while t < InitCmTime
   (the settle): after a step whose robot's kinetic energy is decreasing (its last three
   steps' total below the three before, CVX_Sim::KineticEDecreasing), all its voxels'
   velocities are zeroed (ZeroAllMotion). The networks actuate from t = 0, so without this
   the robot would walk during the settle; the phase simulator has no such rule (it does
   not actuate then).
5. Under the VX1 preset with a floor, a voxel that penetrates the floor at the start of a
   step does not move along it in that step, and ends it with no horizontal velocity: the
   neural simulator's CVXS_Voxel::CalcFloorEffect ends by setting the static-friction flag
   and zeroing the horizontal momentum of every voxel in contact, whatever the friction
   coefficients (infinite friction; the phase simulator applies mu_s and mu_d). This runs
   after the step (``floor_grip``), before the networks' update.

The native kernel (native_step.cpp, neural_step.h) repeats this in the same order with
the same float64 operations (tanh by control.neural.tanh_exact, the CPG by the C
library's sin, which Python's math.sin calls too).
"""

from __future__ import annotations

import dataclasses
import math

import torch

from torchsoft.control.neural import N_SYNAPSES, NEVER, network_step, update_interval
from torchsoft.physics.beam.body import BeamBody, neighbour, own, pad_high
from torchsoft.physics.robots import Robots
from torchsoft.types import Tensor

MIN_SIZE = 0.1  # Voxelyze's MIN_TEMP_FACTOR, as beam.step's phase sizes


@dataclasses.dataclass(frozen=True, slots=True)
class NeuralState:
    """The networks of B robots.

    Attributes:
        hidden1, hidden2: [X+1, Y+1, Z+1, B] float64, the hidden units.
        output: [X+1, Y+1, Z+1, B] float64, the motor outputs (0 in empty cells).
        touch: [X+1, Y+1, Z+1, B] float64, the touch sensor at the last update (+1, -1;
            0 before the first and in empty cells).
        last_update: [B] float64 seconds, t_last (NEVER before the first update).
        energy: [6, B] float64 joules, the robot's kinetic energy after each of its last
            six settle steps, newest first (-1 before them, as Voxelyze's history).
    """

    hidden1: Tensor
    hidden2: Tensor
    output: Tensor
    touch: Tensor
    last_update: Tensor
    energy: Tensor

    def reset(self, where: Tensor, rest: NeuralState) -> NeuralState:
        """Robots ``where`` ([B] bool) back to ``rest`` (divergence containment)."""
        return NeuralState(**{f.name: torch.where(where, getattr(rest, f.name),
                                                  getattr(self, f.name))
                              for f in dataclasses.fields(self)})


@dataclasses.dataclass(frozen=True, slots=True)
class NeuralBody:
    """Static network fields of B robots.

    Attributes:
        synapses: [16, X+1, Y+1, Z+1, B] float64, each voxel's weights (0 in empty cells).
        bonds: [6, X+1, Y+1, Z+1, B] float64, 1 where the voxel is linked to its
            neighbour towards +x, -x, +y, -y, +z, -z (in that order, the order of the sum).
        bond_count: [X+1, Y+1, Z+1, B] float64, its links.
        interval: [B] float64 seconds between updates, T / 5.
    """

    synapses: Tensor
    bonds: Tensor
    bond_count: Tensor
    interval: Tensor



def shift_from(cells: Tensor, direction: int, grid: tuple[int, int, int]) -> Tensor:
    """[..., X+1, Y+1, Z+1, B] the field at each cell's neighbour towards ``direction``
    (0: +x, 1: -x, 2: +y, 3: -y, 4: +z, 5: -z); 0 where that neighbour is off the grid."""
    axis, negative = divmod(direction, 2)
    out = torch.zeros_like(cells)
    if negative:
        neighbour(out, axis, grid)[:] = own(cells, grid)
    else:
        own(out, grid)[:] = neighbour(cells, axis, grid)
    return out


def build_neural(robots: Robots, body: BeamBody) -> NeuralBody:
    """The network fields of ``robots`` (which carry synapses) on ``body``'s cells."""
    dev = body.rest_x.device
    grid = body.grid
    w = pad_high(robots.synapses.to(dev, torch.float64).permute(1, 2, 3, 0, 4))
    synapses = w.permute(4, 0, 1, 2, 3) * body.present.double()  # [16, X+1, Y+1, Z+1, B]
    links = torch.zeros((3, *body.present.shape), dtype=torch.float64, device=dev)
    own(links, grid)[:] = body.link_mask.double()  # from each cell towards +d
    bonds = torch.stack([links[0], shift_from(links[0], 1, grid),
                         links[1], shift_from(links[1], 3, grid),
                         links[2], shift_from(links[2], 5, grid)])
    count = bonds[0]
    for d in range(1, 6):
        count = count + bonds[d]
    return NeuralBody(synapses=synapses.contiguous(), bonds=bonds.contiguous(),
                      bond_count=count.contiguous(),
                      interval=update_interval(body.frequency).to(dev))


def rest_neural(nb: NeuralBody) -> NeuralState:
    """Every network at zero, never updated (VX_Sim::ResetSimulation)."""
    zeros = torch.zeros_like(nb.bond_count)
    return NeuralState(hidden1=zeros, hidden2=zeros.clone(), output=zeros.clone(),
                       touch=zeros.clone(),
                       last_update=torch.full_like(nb.interval, NEVER),
                       energy=torch.full((6, *nb.interval.shape), -1.0, dtype=torch.float64,
                                         device=nb.interval.device))


def neural_size(body: BeamBody, net: NeuralState) -> Tensor:
    """[X+1, Y+1, Z+1, B] the step's rest-size factors 1 + a out (at least MIN_SIZE)."""
    out = net.output.to(body.actuation.dtype)
    return (1.0 + body.actuation * out).clamp_min(MIN_SIZE)


def local_output(nb: NeuralBody, output: Tensor) -> Tensor:
    """[X+1, Y+1, Z+1, B] the mean of each voxel's bonded neighbours' outputs (0 without
    bonds), summed towards +x, -x, +y, -y, +z, -z in turn."""
    grid = tuple(s - 1 for s in output.shape[:3])
    total = torch.zeros_like(output)
    for d in range(6):
        total = total + nb.bonds[d] * shift_from(output, d, grid)
    return torch.where(nb.bond_count > 0, total / nb.bond_count.clamp_min(1.0), 0.0)


def touch_sensor(body: BeamBody, x: Tensor, size: Tensor, voxel_size: float,
                 floor: bool = True) -> Tensor:
    """[X+1, Y+1, Z+1, B] float64 +1 where a voxel penetrates its floor envelope
    (0.5 L s - z > 0, the floor force's test), -1 elsewhere (everywhere without a floor,
    where VX1 would still read its height); 0 in empty cells."""
    depth = 0.5 * voxel_size * size - x[2]
    touching = (depth > 0) & floor
    return torch.where(body.present, torch.where(touching, 1.0, -1.0), 0.0).double()


def floor_grip(body: BeamBody, before: Tensor, x: Tensor, v: Tensor, size: Tensor,
               voxel_size: float) -> tuple[Tensor, Tensor]:
    """The voxel centres and velocities after a step with the neural simulator's floor:
    voxels that penetrated their floor envelope at the step's start (``before``, at the
    step's ``size``) keep their horizontal place and lose their horizontal velocity.

    Args:
        before, x, v: [3, X+1, Y+1, Z+1, B] centres before and after the step, velocities
            after it; size: [X+1, Y+1, Z+1, B] the step's size factors.
    """
    held = (0.5 * voxel_size * size - before[2] > 0) & body.present
    x = torch.cat([torch.where(held, before[:2], x[:2]), x[2:]])
    v = torch.cat([torch.where(held, 0.0, v[:2]), v[2:]])
    return x, v


def due(nb: NeuralBody, net: NeuralState, t: Tensor, running: Tensor) -> Tensor:
    """[B] bool, the robots whose networks update at the step starting at t ([B] s)."""
    return running & (t - net.last_update >= nb.interval)


def cpg(angle: Tensor) -> Tensor:
    """[B] float64 sin(angle) by the C library (math.sin), as the native kernel's std::sin;
    torch.sin differs from it in the last bit for some arguments."""
    return torch.tensor([math.sin(a) for a in angle.double().tolist()], dtype=torch.float64,
                        device=angle.device)


def update(nb: NeuralBody, body: BeamBody, net: NeuralState, now: Tensor, t: Tensor,
           angle: Tensor, x: Tensor, size: Tensor, voxel_size: float,
           floor: bool = True) -> NeuralState:
    """The networks after the step starting at t: updated where ``now`` ([B] bool).

    Args:
        t: [B] float64 the step's start time; angle: [B] float64 2 pi frac(f t).
        x: [3, X+1, Y+1, Z+1, B] the voxel centres after the step; size: its size factors.
    """
    touch = touch_sensor(body, x, size, voxel_size, floor)
    h1, h2, out = network_step(nb.synapses, cpg(angle), touch, local_output(nb, net.output),
                               net.hidden1, net.hidden2, net.output)
    present = body.present
    fresh = now & present  # [X+1, Y+1, Z+1, B]
    return NeuralState(hidden1=torch.where(fresh, h1, net.hidden1),
                       hidden2=torch.where(fresh, h2, net.hidden2),
                       output=torch.where(fresh, out, net.output),
                       touch=torch.where(fresh, touch, net.touch),
                       last_update=torch.where(now, t, net.last_update), energy=net.energy)


def voxel_halves(voxel_size: float, density: float) -> tuple[float, float]:
    """m / 2 and I / 2 of a voxel (m = rho L^3, I = m L^2 / 6), as the kernel gets them."""
    m = density * voxel_size**3
    return 0.5 * m, 0.5 * (m * voxel_size * voxel_size / 6.0)


def kinetic_energy(v: Tensor, w: Tensor, half_mass: float, half_inertia: float) -> Tensor:
    """[B] float64 each robot's kinetic energy, summed over its cells in order (sequentially,
    so that it does not depend on the rest of the batch).

    Args:
        v, w: [3, X+1, Y+1, Z+1, B] velocities and angular velocities (0 in empty cells).
        half_mass, half_inertia: m / 2 and I / 2 of a voxel.
    """
    vx, vy, vz = v.double().unbind(0)
    wx, wy, wz = w.double().unbind(0)
    cell = half_mass * ((vx * vx + vy * vy) + vz * vz) + half_inertia * (
        (wx * wx + wy * wy) + wz * wz)
    return cell.flatten(0, 2).cumsum(0)[-1]


def settle_equilibrium(net: NeuralState, v: Tensor, w: Tensor, settling: Tensor,
                       half_mass: float, half_inertia: float
                       ) -> tuple[NeuralState, Tensor, Tensor]:
    """VX1's equilibrium mode after a settle step: robots ``settling`` ([B] bool) whose
    kinetic energy is decreasing stop dead; each settling robot's energy after the step
    (0 when stopped) enters its history. Returns the networks and the new v, w."""
    h = net.energy
    decreasing = (h[0] + h[1]) + h[2] < (h[3] + h[4]) + h[5]
    stop = settling & decreasing
    v = torch.where(stop, 0.0, v)
    w = torch.where(stop, 0.0, w)
    energy = kinetic_energy(v, w, half_mass, half_inertia)
    history = torch.where(settling, torch.cat([energy[None], h[:5]]), h)
    return dataclasses.replace(net, energy=history), v, w


__all__ = ["N_SYNAPSES", "NeuralBody", "NeuralState", "build_neural", "due", "local_output",
           "neural_size", "rest_neural", "touch_sensor", "update"]
