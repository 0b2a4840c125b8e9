# Paper eq. 3: R = sum_k w_k R_k. Weights are ours (the paper gives none); the constants are eq. 4-8's.
success: 1.0         # w_success
safety: 0.2          # w_safety
comfort: 0.05        # w_comfort
efficiency: 0.1      # w_efficiency
interaction: 0.05    # w_interaction
collision_value: -10.0         # eq. 4, collision
completion_value: 10.0         # eq. 4, task complete
no_feasible_plan_value: -5.0   # eq. 4, the planner found no feasible trajectory
safety_distance_scale: 0.2     # eq. 5: -1 / (1 + 0.2 d_min^2)
comfort_accel_scale: 0.5       # eq. 7: -0.5 |delta a_x|
comfort_steering_scale: 0.2    # eq. 7: -0.2 |delta steering|
