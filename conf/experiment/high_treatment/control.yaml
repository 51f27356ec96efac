# @package _global_
# paper_high treatment: controller protection (the threshold plays no part).
protection: control
