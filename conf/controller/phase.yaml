# @package _global_
# The open-loop controller (the default): a phase offset per voxel on one global sine,
# with a frequency read from the controller network (Cheney et al. 2018; the authors' code).
genome:
  controller: phase
