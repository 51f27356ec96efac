# Local parallel sweeps: one process per job through joblib (the `cluster` extra,
# pip install -e '.[cluster]'). scripts/evolve.py gives every joblib job one torch thread.
#   python scripts/evolve.py -m hydra/launcher=local seed='range(1,4)' protection=none,morph,control
defaults:
  - joblib

n_jobs: 2          # parallel jobs; each uses one torch thread
backend: loky
