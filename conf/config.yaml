# bida's root config: `python -m bida.train algo=sac env=intersection`,
# `python -m bida.evaluate method=rule env=highway eval.episodes=20`. Every key, its default and
# its meaning are in the schemas (bida.config.Config and the dataclasses it builds on).
defaults:
  - config_schema
  - algo: sac
  - env: highway
  - reward: default
  - train: default
  - search: default
  - motion: default
  - _self_

hydra:
  output_subdir: null  # the task writes .hydra/ itself once it accepts the run dir
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [train.progress, train.resume, hydra.launcher.n_jobs, runtime.threads]
