# @package _global_
# Jump: fitness is the highest rise of the centre of mass above its height at the settle's
# end (voxel lengths), sampled every 10 steps, on the flat floor with stick-slip friction.
task: jump
sim:
  world: {kind: flat}
  friction: stick_slip
  fitness: lift
