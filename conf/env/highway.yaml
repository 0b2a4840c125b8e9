# Multi-lane highway, paper Table I. gym.make("bida/highway-v0", config={...}) takes these keys
# (all but name/backend).
defaults:
  - highway_schema
  - _self_

name: highway
backend: highway_env
# --- Table I ---
lanes: 5                      # lane number
lane_width: 3.5               # [m]
vehicles_count: 20            # surrounding vehicles: 10 / 20 / 30
speed_limit_kmh: 120.0        # road speed limit
sv_speed_kmh: [80.0, 120.0]   # SV desired speeds, uniform
sv_model: idm_mobil           # SV behaviour: IDM + MOBIL lane changes (idm: no lane changes)
simulation_frequency: 20      # [Hz]
# --- decisions and the ego ---
policy_frequency: 2           # decisions per second
duration: 20.0                # episode time limit [s]
ego_speed_kmh: 100.0          # initial speed
ego_target_speeds_kmh: [60.0, 75.0, 90.0, 105.0, 120.0]   # FASTER / SLOWER steps
ego_accel_limits: [-6.0, 3.0] # [m/s^2]
target_lane_distance: [1, 2]  # the target lane is this many lanes away (drawn uniformly)
settle_lateral: 0.3           # settled: within this of the target lane's centre [m] ...
settle_heading: 0.05          # ... and this of its heading [rad]
# --- scene ---
road_length: 2000.0           # [m]
ego_start: 300.0              # ego's initial position along the road [m]
spawn_window: [-80.0, 200.0]  # SVs are placed this far behind / ahead of the ego [m]
spawn_gap: 15.0               # at reset, two vehicles in a lane are at least spawn_gap ...
spawn_headway: 1.0            # ... + spawn_headway * speed apart [m, s]; the window grows if needed
# --- observation and metrics ---
sensing_range: 100.0          # [m]
observed_objects: 10          # K nearest road users in the observation
interaction_radius: 60.0      # SVs farther than this cannot be braking because of the ego [m]
invasive_decel: -2.0          # an invasive action: an SV braking below this because of the ego [m/s^2]
