# torchsoft evolution (scripts/evolve.py). The defaults are a demo that runs in a few
# minutes on 2 CPU cores: R=5, 25 parents, 150 generations, a short evaluation.
# The paper's setups: +experiment=paper_low, +experiment=paper_high (with -m).
defaults:
  - evolve_schema          # torchsoft.evolution.settings.EvolveSettings
  - _self_
  - protection: morph      # none | morph | control
  - controller: phase      # phase | neural (closed-loop networks, docs/neural.md)
  - physics: vx1           # vx1 (the paper's simulator) | vx2 (the Voxelyze library)
  - task: flat             # flat (the paper's) | climb_steps | rough_walk | jump | slope

threshold: 0.0             # fraction of R^3 cells a body mutation must change to reset age
treatments: []             # several in one batch, replacing protection: [none,morph,control]
                           # or [{protection: morph, threshold: 0.2}, none]; [] = [protection]
resolution: low            # low (R=5) | high (R=10) | an int >= 2
seed: 1
trials: 1                  # consecutive seeds from `seed` per treatment, one tensor batch
generations: 150
population: 25
checkpoint_every: 25
device: cpu
threads: 0                 # torch threads; 0: 1 per joblib job, else SLURM_CPUS_PER_TASK or all allowed CPUs

# torchsoft.SimConfig fields. The demo evaluates for a short time; the paper used
# settle_time 0.5 s and 20 cycles (the SimConfig defaults, see experiment/paper_*.yaml).
sim:
  settle_time: 0.2
  cycles: 8.0

# torchsoft.genome.GenomeConfig fields (defaults: the authors' code).
genome: {}

log:
  progress: auto           # auto | bar | lines | off
  line_every_s: 10.0
  champion_every: 0        # 0: champions at every checkpoint
  rerun: true              # trial-<seed>.rrd per trial; open with `rerun trial-1.rrd`
  viewer: none             # none | spawn (desktop viewer) | web (127.0.0.1, prints the URL)
  waterfall_every: 1       # generations between rainbow-waterfall/Pareto snapshots; 0: off
  gait_every: 100          # generations between champion gaits (from 0); 0: final gait only
  gait_frames: 100         # frames per gait

hydra:
  job:
    chdir: false
  output_subdir: null      # scripts/evolve.py writes .hydra/ once a launch is accepted
  run:  # treatments_name: the treatments' labels, e.g. morph-t0 or none+morph-t0 (scripts/evolve.py)
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${treatments_name:${protection},${threshold},${treatments}}-s${seed}
  sweep:  # sweep_name: the command's overrides, so that the same command finds its sweep again
    dir: multirun/${sweep_name:${hydra.overrides.task}}
    subdir: ${treatments_name:${protection},${threshold},${treatments}}-s${seed}-r${resolution}
