# @package _global_
# Jump: fitness is the highest rise of the centre of mass above its height at the settle's
# end (voxel lengths), on the flat floor with stick-slip friction. Sampled every 20 steps
# (~13 ms at R=5's time step), which reads a jump's peak to within g (13 ms / 2)^2 / 2, about
# 0.02 voxel lengths; each sample ends a call of the native kernel, so every 10 steps
# costs 2.5x the evaluation time of the flat task, every 20 about 2x.
task: jump
sim:
  world: {kind: flat}
  friction: stick_slip
  fitness: lift
  sample_every: 20
