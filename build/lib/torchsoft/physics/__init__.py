"""Batched explicit voxel-spring physics (see docs/physics.md)."""
