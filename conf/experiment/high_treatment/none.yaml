# @package _global_
# paper_high treatment: no protection, (25+25) truncation on fitness.
protection: none
