# @package _global_
# Cheney et al. 2018, side note: the closed-loop neural-network controllers at R=10.
# Morphological protection with a 20% threshold against none, controller protection
# (a controller child is reborn when it changed > 5% of the synapse entries) and
# morphological protection with no threshold; the paper reports 31.3 voxels (t=0.2),
# 13.9 (none), 15.4 (control) and 17.2 (morph, t=0), all p <= 7.3e-8. The authors' run
# (cppn/mainSoftbotTwoNetworks_neuralNet.py): 25 parents, 0.3 s settle + 20 cycles at
# 10 Hz, self-collision on, 5000 generations. All four treatments share one batch:
#   python scripts/evolve.py +experiment=paper_high_neural
defaults:
  - override /controller: neural

treatments:
  - none
  - control
  - {protection: morph, threshold: 0.0}
  - {protection: morph, threshold: 0.2}
resolution: high
threshold: 0.2
seed: 1
trials: 30
generations: 5000
population: 25
checkpoint_every: 100
sim:
  settle_time: 0.3
  cycles: 20.0
  self_collision: true
  backend: auto
log:
  champion_every: 500
hydra:
  run:
    dir: outputs/paper_high_neural
