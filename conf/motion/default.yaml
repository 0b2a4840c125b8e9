# The lower level (paper Sec. III-A.3): a Frenet lattice planner at each decision, a kinematic-
# bicycle MPC (CasADi) at every simulation step. Schema: bida.motion.config.MotionConfig.
lattice:
  dt: 0.1                      # time step of the planned trajectories [s]
  path_spacing: 0.5            # reference paths (lane centrelines) sampled every ... [m]
  end_times: [1.0, 2.0, 3.0, 4.0, 5.0]   # sampled manoeuvre durations [s]; the horizon is the longest
  lateral_offsets: [-0.25, 0.0, 0.25]    # sampled end offsets around the target lane's centre [m]
  speed_offsets: [-2.0, 0.0, 2.0]        # sampled end speeds around the target speed [m/s]
  max_speed: 36.0              # reject faster plans [m/s]
  speed_reach: 0.6             # end speeds are clipped to v0 + speed_reach * accel_limits * T
  accel_limits: [-6.0, 3.0]    # reject plans outside these tangential accelerations [m/s^2]
  max_curvature: 0.12          # reject plans curving more [1/m] (MPC steering bound: ~0.13)
  max_lateral_accel: 5.0       # reject plans with more lateral acceleration [m/s^2]
  curve_lateral_accel: 3.0     # the target speed is capped to take curves ahead with this [m/s^2]
  low_speed: 1.0               # below this [m/s] curvature is not checked, heading follows the path
  safety_margin: 0.5           # reject plans closer than this to a predicted road user [m]
  stop_margin: 0.5             # at target speed 0 the ego's front stops this far before a stop line [m]
  stop_offsets: [0.0, 1.0, 2.0]          # sampled stopping points this much further back [m]
  braking_decels: [-2.0, -4.0, -6.0]     # emergency stops tried when no plan passes [m/s^2]
  circles: 3                   # covering circles per road user for the clearance
  ignore_followers: true       # users right behind the ego in its lane keep their own distance
  replan_tolerance: 0.5        # replan from the previous plan while the ego is this close to it [m]
  w_lateral_jerk: 1.0          # cost: integral of squared lateral jerk
  w_longitudinal_jerk: 0.03    # ... of squared longitudinal jerk (a speed step is reached in 1-2 s)
  w_time: 10.0                 # ... per second of manoeuvre
  w_lateral_offset: 200.0      # ... per squared metre off the target lane's centre (settle on it)
  w_speed: 20.0                # ... per squared m/s off the target speed (reach the meta-action's)
  w_proximity: 5.0             # ... of proximity, integral of exp(-clearance / proximity_scale)
  proximity_scale: 2.0         # [m]
  w_stop_gap: 2.0              # ... per squared metre a stop ends short of its stop line's margin
mpc:
  horizon: 20                  # N steps
  dt: 0.1                      # [s] per step
  substeps: 2                  # Euler steps per MPC step (dt / substeps = the simulator's 0.05 s)
  w_lateral: 20.0              # cost per squared metre of lateral error to the reference
  w_longitudinal: 1.0          # ... of longitudinal error
  w_heading: 10.0              # ... per squared radian of heading error
  w_speed: 1.0                 # ... per squared m/s of speed error
  w_accel: 0.05                # ... per squared m/s^2 of acceleration
  w_steering: 1.0              # ... per squared radian of steering
  w_accel_rate: 0.5            # ... per squared change of acceleration between steps
  w_steering_rate: 20.0        # ... per squared change of steering between steps
  terminal_factor: 2.0         # the last step's tracking terms count this much more
  accel_limits: [-6.0, 3.0]    # [m/s^2] (the scenario's ego_accel_limits)
  max_steering: 0.6            # [rad]
  max_steering_rate: 1.0       # [rad/s]
  max_speed: 40.0              # [m/s] (highway-env's Vehicle.MAX_SPEED)
  solver: sqpmethod            # sqpmethod (SQP with qrqp QPs) or ipopt
  max_iter: 10                 # SQP / IPOPT iterations per call
  fallback_decel: -4.0         # on solver failure: brake with this along the current lane [m/s^2]
  solver_options:              # casadi.nlpsol options of each solver
    sqpmethod:
      qpsol: qrqp
      qpsol_options: {print_iter: false, print_header: false, error_on_fail: false}
      print_header: false
      print_iteration: false
      print_status: false
      print_time: false
      error_on_fail: false
    ipopt:
      print_time: false
      error_on_fail: false
      ipopt: {print_level: 0, sb: "yes"}
