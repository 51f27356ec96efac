# @package _global_
# Protection "control" (Cheney et al. 2018; docs/design.md); the group sets the top-level key `protection`.
protection: control
