# @package _global_
# A few hundred steps with small networks: `python -m bida.train train=smoke`.
train:
  steps: 300
  num_envs: 1
  checkpoint_every: 100
  progress: false
algo:
  hidden_sizes: [32, 32]
  frames_per_batch: 50
  random_frames: 50
