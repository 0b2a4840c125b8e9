# Slurm via submitit: `python -m bida.train -m hydra/launcher=slurm seed=0,1,2 ...`.
# Set partition / account for your cluster (e.g. hydra.launcher.partition=cpu).
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 2
mem_gb: 8
