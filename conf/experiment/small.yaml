# @package _global_
# A reduced reproduction of Cheney et al. 2018 at R=5 that finishes in under 45 minutes
# on a 2-core CPU (REPRODUCTION.md): 10 trials per treatment (seeds 1..10, one tensor
# batch), 700 generations, all three protections, a short evaluation. Run with:
#   python scripts/evolve.py -m +experiment=small threads=2
#   python scripts/analyze.py multirun/<date>/<time> --generations 100 350 700
#       --within 100 700 --morph-generations 100 350 700
# Why these numbers: trials and generations cost the same per evaluation, and the
# protection effect needs generations (the paper's no-protection runs stalled only after
# ~1000 of 5000), so trials stay at the minimum of 10 and the evaluation is cut to a
# 0.2 s settle plus 4 actuation cycles (0.6-1.0 s instead of 2.5-4.5 s): fewer cycles
# measure a shorter distance, but a gait's distance per cycle ranks robots much as 20
# cycles would. Nothing about selection or mutation is changed.
resolution: low
threshold: 0.0
seed: 1
trials: 10
generations: 700
population: 25
checkpoint_every: 25
sim:
  settle_time: 0.2
  cycles: 4.0
  backend: auto
log:
  champion_every: 25
hydra:
  sweeper:
    params:
      protection: none,morph,control
