# @package _global_
# paper_high treatment: morphological protection, 20% threshold (the paper's best).
protection: morph
threshold: 0.2
