# bida's root config: `python -m bida.train algo=sac env=intersection`,
# `python -m bida.evaluate method=rule env=highway eval.episodes=20`.
defaults:
  - config_schema
  - algo: sac
  - env: highway
  - reward: default
  - train: default
  - search: default
  - motion: default
  - _self_

seed: 0
method: rule          # decision-maker for bida.evaluate: bida (search + trained networks), mcts,
                      # sac (a trained policy alone, greedy), rule (MOBIL / IDM), random
checkpoint: null      # training run dir whose networks method=bida / sac use
eval:
  episodes: 20
  seed: 0
  closed_loop: true   # highway_env: the ego driven by the lattice planner + MPC (false: highway-env's controllers)
  resume: true        # keep the episodes a killed run in the same run dir finished (highway_env)
  progress: true      # progress bar (episodes)
record:               # Rerun recordings (highway_env backend): <run dir>/recordings/*.rrd
  enabled: false
  episodes: 1         # the first this many episodes

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [train.progress, train.resume, hydra.launcher.n_jobs]
rule:                 # the rule-based drivers (MOBIL on the highway, IDM + gap acceptance at the T)
  brake_below: -0.5          # IDM acceleration below which the driver picks SLOWER [m/s^2]
  accelerate_above: 0.5      # ... above which it picks FASTER
  critical_gap_s: 5.0        # T: accepted time gap to the conflict point [s]
  conflict_range: 80.0       # T: vehicles farther than this are ignored [m]
  stop_margin: 1.0           # T: wait this far before the side road's crosswalk [m]
  max_braking_imposed: null  # highway: MOBIL's b_safe [m/s^2]; null = highway-env's value
  direct: false              # true: highway-env's IDM / MOBIL drive the ego itself (no meta-actions)
