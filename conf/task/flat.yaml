# @package _global_
# The paper's task (the default): walk as far as possible over the flat floor at z = 0,
# with the preset's floor friction (VX1's); fitness: the centre of mass's planar distance.
task: flat
sim:
  world: {kind: flat}
  friction: preset
  fitness: xy
