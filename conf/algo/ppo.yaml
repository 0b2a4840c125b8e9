# algo=ppo: clipped PPO with GAE (bida.rl.configs.PPOConfig).
defaults:
  - ppo_schema
