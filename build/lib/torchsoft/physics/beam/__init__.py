"""The beam model: Voxelyze's rigid voxels joined by beam elements (docs/beam.md)."""
