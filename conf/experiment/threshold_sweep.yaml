# @package _global_
# The morphological-protection threshold sweep of Cheney et al. 2018 (the paper found
# 0.2 best at R=10): protection=morph at thresholds 0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5,
# R=10, seeds 1..30 in one batch per threshold, 5000 generations. Run with:
#   python scripts/evolve.py -m +experiment=threshold_sweep
# At R=5 (a threshold of 0.05 is then 7 of 125 cells):
#   python scripts/evolve.py -m +experiment=threshold_sweep resolution=low
protection: morph
resolution: high
threshold: 0.0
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
      threshold: 0.0,0.05,0.1,0.2,0.3,0.4,0.5
