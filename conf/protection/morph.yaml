# @package _global_
# Protection "morph" (SPEC section 4); the group sets the top-level key `protection`.
protection: morph
