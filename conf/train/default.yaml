# The paper's budget: 100 000 update steps (environment steps of experience).
steps: 100000
num_envs: 1             # > 1: ParallelEnv workers
checkpoint_every: 5000  # steps between atomic checkpoints
resume: false           # true: continue from the run dir's last checkpoint
progress: true          # progress bar with steps/s and recent episode reward
torch_threads: 1        # small networks: one thread per run, so seeds can run side by side
