# @package _global_
# The beam model as VX1, voxcad-code-2014: the simulator behind the paper's numbers (the
# default; ts.SimConfig()). docs/physics.md lists what differs from vx2.
sim:
  voxelyze: vx1
  volumetric: false
