# algo=trpo: TRPO with GAE (bida.rl.configs.TRPOConfig).
defaults:
  - trpo_schema
