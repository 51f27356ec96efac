# @package _global_
# Cheney et al. 2018, R=10: morphological protection with a 20% threshold against
# morphological protection with no threshold, controller protection and none (seeds
# 1..30 in one batch per treatment, 5000 generations). Run with:
#   python scripts/evolve.py -m +experiment=paper_high
# The four treatments of the paper at R=10 are not a grid of protection x threshold (the
# threshold only matters to morph), so the sweep is over the config group
# experiment/high_treatment: morph_t0.2, morph_t0, control, none. One of them alone:
#   python scripts/evolve.py +experiment=paper_high +experiment/high_treatment=morph_t0
resolution: high
threshold: 0.2
seed: 1
trials: 30
generations: 5000
population: 25
checkpoint_every: 100
sim:
  settle_time: 0.5
  cycles: 20.0
  backend: auto
log:
  champion_every: 500
hydra:
  sweeper:
    params:
      +experiment/high_treatment: morph_t0.2,morph_t0,control,none
