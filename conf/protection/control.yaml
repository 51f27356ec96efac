# @package _global_
# Protection "control" (SPEC section 4); the group sets the top-level key `protection`.
protection: control
