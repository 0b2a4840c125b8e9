# The paper's budget: 100 000 update steps (environment steps of experience).
steps: 100000
num_envs: null          # environments per collector step; null: world_batch on env.backend=torch, 1 on highway_env
world_batch: 32         # scenes the batched world steps at once when num_envs is null
checkpoint_every: 5000  # steps between atomic checkpoints
resume: false           # true: continue from the run dir's last checkpoint
progress: true          # progress bar with steps/s and recent episode reward
torch_threads: 1        # small networks: one thread per run, so seeds can run side by side
