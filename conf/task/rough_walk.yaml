# @package _global_
# Walk over rough ground: bumps up to half a voxel tall every 3 voxels (seeded);
# fitness: the planar distance, as on the flat floor. Stick-slip friction.
task: rough_walk
sim:
  world: {kind: rough, height: 0.5, wavelength: 3.0, seed: 0}
  friction: stick_slip
  fitness: xy
