defaults:
  - ppo_schema
  - _self_

name: ppo
