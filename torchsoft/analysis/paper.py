"""The published R=5 numbers of Cheney, Bongard, SunSpiral & Lipson 2018 (J. R. Soc.
Interface 15: 20170937), which report.table1_markdown and fitness.png set ours beside.

The paper's Table 1 is at generation 5000 over 30 trials a treatment; its text also gives
the mean best distances at generation 1000 (morph 25.93, none 20.99). ``None`` marks a
number the paper does not give.
"""

PROTECTIONS = ("none", "morph", "control")  # the paper's column order

# The mean best distances (voxel lengths) the paper gives, per protection: (generation, value).
BEST_DISTANCE_R5 = {"morph": ((1000, 25.93), (5000, 31.95)),
                    "none": ((1000, 20.99), (5000, 21.72)),
                    "control": ((5000, 22.05),)}

# Table 1 at generation 5000: measure (results_rows' key) -> value per protection.
TABLE1_R5 = {
    "best_fitness": {"none": 21.72, "morph": 31.95, "control": 22.05},
    "overtakes": {"none": 1.4, "morph": 76.7, "control": 1.3},
    "best_so_far_morphologies": {"none": 10.1, "morph": 24.2, "control": None},
    "controller_overtakes": {"none": None, "morph": None, "control": 74.5},
}
MEASURES = {"best_fitness": "mean best distance", "overtakes": "morphological overtakes",
            "best_so_far_morphologies": "best-so-far morphologies",
            "controller_overtakes": "controller overtakes"}

# The rank-sum p-values of best distance at generation 5000.
P_R5 = {("morph", "none"): 6e-6, ("morph", "control"): 1e-4, ("none", "control"): 0.24}
