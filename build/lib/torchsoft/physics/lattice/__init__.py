"""The 8-corner-node spring lattice: torchsoft's first, fast model (docs/physics.md)."""
