# SLURM sweeps through submitit (the `cluster` extra). One SLURM job per sweep point;
# set the partition (and account) for your cluster, e.g.
#   python scripts/evolve.py -m +experiment=paper_low hydra/launcher=slurm \
#       hydra.launcher.partition=gpu
# A job that is preempted or times out can be relaunched with the same command: each
# sweep point resumes from the checkpoint in its own sweep subdirectory.
defaults:
  - submitit_slurm

timeout_min: 2880
cpus_per_task: 4
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 16
nodes: 1
partition: null
array_parallelism: 64
name: torchsoft-evolve
