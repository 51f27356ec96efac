# @package _global_
# Climb a staircase that starts a voxel in front of the robot: treads 3 L deep, each half
# a voxel higher; fitness: the height its centre of mass gains (voxel lengths). Stick-slip
# friction, which holds a foot on a tread's edge as Coulomb does (docs/tasks.md).
task: climb_steps
sim:
  world: {kind: steps, rise: 0.5, run: 3.0, start: 1.0}
  friction: stick_slip
  fitness: climb
