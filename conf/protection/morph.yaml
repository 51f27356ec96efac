# @package _global_
# Protection "morph" (Cheney et al. 2018; docs/design.md); the group sets the top-level key `protection`.
protection: morph
