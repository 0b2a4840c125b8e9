# `python -m bida.train`: the root config, training on the batched torch world by default
# (`env.backend=highway_env` trains on highway-env itself, ~100x slower).
defaults:
  - config
  - _self_

env:
  backend: torch
