# @package _global_
# Cheney et al. 2018, R=5: 30 trials (seeds 1..30, one batch per treatment), 5000
# generations, all three protections. Run with:
#   python scripts/evolve.py -m +experiment=paper_low
resolution: low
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
      protection: none,morph,control
