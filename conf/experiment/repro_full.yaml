# @package _global_
# A reduced reproduction of Cheney et al. 2018 at R=5 with the paper's evaluation (0.5 s
# settle + 20 actuation cycles): 10 trials per treatment (seeds 1..10) of none, morph
# (threshold 0) and control, all 30 trials in ONE tensor batch of 750 children per
# generation. Run with:
#   python scripts/evolve.py +experiment=repro_full threads=2 generations=<G>
#   python scripts/analyze.py outputs/repro_full
# generations: 300 is a placeholder; size it from a measured generation time (a few
# generations of this config, e.g. generations=4 hydra.run.dir=/tmp/probe) and the
# wall-clock budget. The 1000-generation reproduction runs in batches of seeds that each
# finish inside a working session (a trial is bit-identical in any batch), e.g.
#   python scripts/evolve.py +experiment=repro_full generations=1000 trials=1 seed=2 \
#       hydra.run.dir=outputs/repro_1000/seed2
# and pools them through each batch's analysis/generations.csv.gz (REPRODUCTION.md).
treatments: [none, morph, control]
resolution: low
threshold: 0.0
seed: 1
trials: 10
generations: 300
population: 25
checkpoint_every: 10
sim:
  settle_time: 0.5
  cycles: 20.0
log:
  champion_every: 50
hydra:
  run:
    dir: outputs/repro_full
