# Discrete SAC over the meta-actions (TorchRL DiscreteSACLoss); keys: bida/rl/configs.py.
defaults:
  - sac_schema
  - _self_

name: sac
gamma: 0.95                 # 0.99 let the soft value over-estimate on the highway
target_entropy_weight: 0.5  # target entropy = 0.5 * log(#actions); 0.2 collapsed the policy
frames_per_batch: 256       # collected per update round (32 scenes x 8 steps on the batched world)
updates_per_frame: 0.25     # gradient steps per environment step
