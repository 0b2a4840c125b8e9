algo:
  name: sac
  network: mlp
  hidden_sizes:
  - 256
  - 256
  attention_size: 64
  attention_heads: 4
  lr: 0.0003
  gamma: 0.95
  frames_per_batch: 256
  random_frames: 1000
  batch_size: 256
  buffer_size: 100000
  tau: 0.005
  target_entropy_weight: 0.5
  alpha_init: 0.2
  updates_per_frame: 0.25
env:
  name: highway
  backend: highway_env
  vehicles_count: 20
  lanes: 5
  lane_width: 3.5
  speed_limit_kmh: 120.0
  sv_speed_kmh:
  - 80.0
  - 120.0
  sv_model: idm_mobil
  simulation_frequency: 20
  policy_frequency: 2
  duration: 20.0
  ego_speed_kmh: 100.0
  ego_target_speeds_kmh:
  - 60.0
  - 75.0
  - 90.0
  - 105.0
  - 120.0
  ego_accel_limits:
  - -6.0
  - 3.0
  sensing_range: 100.0
  observed_objects: 10
  interaction_radius: 60.0
  invasive_decel: -2.0
  invasive_release: -1.0
  invasive_min_speed: 1.0
  manoeuvre_window: 4.0
  spawn_gap: 15.0
  reward:
    success: 1.0
    safety: 0.2
    comfort: 0.05
    efficiency: 0.1
    interaction: 0.05
    collision_value: -10.0
    completion_value: 10.0
    no_feasible_plan_value: -5.0
    safety_distance_scale: 0.2
    comfort_accel_scale: 0.5
    comfort_steering_scale: 0.2
  road_length: 2000.0
  ego_start: 300.0
  spawn_window:
  - -80.0
  - 200.0
  target_lane_distance:
  - 1
  - 2
  settle_lateral: 0.3
  settle_heading: 0.05
  spawn_headway: 1.0
reward:
  success: 1.0
  safety: 0.2
  comfort: 0.05
  efficiency: 0.1
  interaction: 0.05
  collision_value: -10.0
  completion_value: 10.0
  no_feasible_plan_value: -5.0
  safety_distance_scale: 0.2
  comfort_accel_scale: 0.5
  comfort_steering_scale: 0.2
seed: 0
method: rule
checkpoint: null
eval:
  episodes: 1
  seed: 0
  closed_loop: true
  resume: true
  progress: false
record:
  enabled: false
  episodes: 1
rule:
  brake_below: -0.5
  accelerate_above: 0.5
  critical_gap_s: 5.0
  conflict_range: 80.0
  stop_margin: 1.0
  max_braking_imposed: null
  direct: false
train:
  steps: 100000
  num_envs: null
  world_batch: 32
  checkpoint_every: 5000
  resume: false
  progress: true
  torch_threads: 1
search:
  simulations: 100
  parallel: 16
  max_depth: 8
  c: 1.5
  ucb_c: 1.414
  gamma: 0.95
  rollout_horizon: 4
  normalize_q: true
  decision: visits
  model: interactive
  model_dt: 0.125
  root: gumbel
  considered: 16
  gumbel_scale: 1.0
  maxvisit_init: 50.0
  value_scale: 0.1
motion:
  lattice:
    dt: 0.1
    path_spacing: 0.5
    end_times:
    - 1.0
    - 2.0
    - 3.0
    - 4.0
    - 5.0
    lateral_offsets:
    - -0.25
    - 0.0
    - 0.25
    speed_offsets:
    - -2.0
    - 0.0
    - 2.0
    max_speed: 36.0
    speed_reach: 0.6
    accel_limits:
    - -6.0
    - 3.0
    max_curvature: 0.12
    max_lateral_accel: 5.0
    curve_lateral_accel: 3.0
    low_speed: 1.0
    safety_margin: 0.5
    stop_margin: 0.5
    stop_offsets:
    - 0.0
    - 1.0
    - 2.0
    fallback_decels:
    - 0.0
    - -2.0
    - -4.0
    - -6.0
    lane_tolerance: 0.5
    comfort_decel: -4.0
    circles: 3
    ignore_followers: true
    replan_tolerance: 0.5
    w_lateral_jerk: 1.0
    w_longitudinal_jerk: 0.03
    w_time: 10.0
    w_lateral_offset: 200.0
    w_speed: 20.0
    w_proximity: 5.0
    w_stop_gap: 2.0
    proximity_scale: 2.0
  mpc:
    horizon: 20
    dt: 0.1
    substeps: 2
    w_lateral: 20.0
    w_longitudinal: 1.0
    w_heading: 10.0
    w_speed: 1.0
    w_accel: 0.05
    w_steering: 1.0
    w_accel_rate: 0.5
    w_steering_rate: 20.0
    terminal_factor: 2.0
    accel_limits:
    - -6.0
    - 3.0
    max_steering: 0.6
    max_steering_rate: 1.0
    max_speed: 40.0
    solver: sqpmethod
    max_iter: 10
    solver_options:
      sqpmethod:
        qpsol: qrqp
        qpsol_options:
          print_iter: false
          print_header: false
          error_on_fail: false
        print_header: false
        print_iteration: false
        print_status: false
        print_time: false
        error_on_fail: false
      ipopt:
        print_time: false
        error_on_fail: false
        ipopt:
          print_level: 0
          sb: 'yes'
    fallback_decel: -4.0
  prediction: interactive
  forecast_dt: 0.25
