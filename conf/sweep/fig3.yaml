# @package _global_
# Fig. 3 (Sec. III-B) as one resumable sweep: TRPO, PPO and SAC x both scenarios x 10 seeds,
# train.steps each (the paper's 100 000), both cores (joblib, one thread per run):
#   python -m bida.train -m +sweep=fig3
#   python -m bida.plot curves multirun/fig3
# Interrupt it at any point and run the same command again: finished runs are skipped (their
# checkpoint is at train.steps), killed runs resume from their last checkpoint with metrics.csv
# cut back to it (no step twice), runs not started yet start. Each run's dir is fixed by its
# algorithm, scenario and seed. A subset: name it, e.g. `seed=0,1,2 env=highway`; on Slurm
# add hydra/launcher=slurm.
defaults:
  - override /hydra/launcher: joblib

train:
  resume: true
  progress: false     # jobs share the terminal: each run logs to its train.log

hydra:
  sweep:
    dir: multirun/fig3
    subdir: ${algo.name}_${env.name}/seed${seed}
  sweeper:
    params:
      algo: sac,ppo,trpo
      env: highway,intersection
      seed: range(10)
