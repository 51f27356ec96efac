# @package _global_
# paper_high treatment: morphological protection, no threshold (any body change).
protection: morph
threshold: 0.0
