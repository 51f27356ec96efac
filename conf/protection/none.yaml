# @package _global_
# Protection "none" (SPEC section 4); the group sets the top-level key `protection`.
protection: none
