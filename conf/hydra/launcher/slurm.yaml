# SLURM sweeps (the `cluster` extra): torchsoft's launcher (hydra_plugins/torchsoft_slurm),
# Hydra's submitit launcher plus a size check against the partition, pending reasons while
# jobs wait, one line per job that did not finish, and timeouts requeued. One array job per
# sweep; each sweep point is one job. Set the partition (and account) for your cluster:
#   python scripts/evolve.py -m +experiment=paper_low hydra/launcher=slurm \
#       hydra.launcher.partition=<partition>
# The sweep directory comes from the command's overrides (conf/config.yaml), so relaunching
# the same command resumes every unfinished point from its last checkpoint (a finished
# point is not submitted again). A paper_low point (30 trials, 5000 generations) measured
# 0.5 GB peak RSS and 11-12 s a generation on one thread (README, Running on a cluster).
defaults:
  - torchsoft_slurm

timeout_min: 1440         # a timed-out job checkpoints at SIGUSR2 and is requeued (below)
cpus_per_task: 4          # scripts/evolve.py runs this many torch threads (threads=0)
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 4
nodes: 1
partition: null           # null: the cluster's default partition
array_parallelism: 64
max_num_timeout: 3        # requeues after a time limit; each resumes from its checkpoint
signal_delay_s: 120       # SIGUSR2 this long before the limit: time to write a checkpoint
pending_report_s: 120     # seconds between "N jobs pending (reason)" lines
name: torchsoft-evolve
