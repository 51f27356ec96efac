# @package _global_
# Cheney et al. 2018, R=10: morphological protection with a 20% threshold against
# no threshold, controller protection and none (30 seeds each, 5000 generations).
# Run with:
#   python scripts/evolve.py -m +experiment=paper_high
# which sweeps the four treatments of SPEC section 5 (morph at threshold 0.2 and 0).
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
      protection: morph,control,none
