# @package _global_
# The closed-loop controller: a recurrent network in every voxel with a bias, the CPG
# sine (10 Hz), a touch sensor and its bonded neighbours' outputs; the controller network
# paints its synapse matrix (torchsoft.control.neural, docs/neural.md). Under
# protection=control a controller child is reborn only when it changed more than
# 0.05 * R^3 * 16 synapse entries.
genome:
  controller: neural
