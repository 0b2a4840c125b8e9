# algo=sac: discrete SAC over the meta-actions (bida.rl.configs.SACConfig).
defaults:
  - sac_schema
