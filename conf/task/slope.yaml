# @package _global_
# Walk uphill: the whole floor tilted 10 degrees about the y axis, rising along +x (gravity
# stays -z); fitness: the signed +x distance. Stick-slip friction, under which a body at
# rest holds on the slope (Coulomb: up to tan(angle) = mu_s; VX1's rule slides).
task: slope
sim:
  world: {kind: slope, angle: 10.0}
  friction: stick_slip
  fitness: x
