# @package _global_
# The beam model as VX2, the Voxelyze library (Hiller & Lipson 2014): its volumetric
# (Poisson) stress, E_hat time step, collision and friction (ts.SimConfig.voxelyze2()).
sim:
  voxelyze: vx2
  volumetric: true
