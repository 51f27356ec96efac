# @package _global_
# Protection "none" (Cheney et al. 2018; docs/design.md); the group sets the top-level key `protection`.
protection: none
