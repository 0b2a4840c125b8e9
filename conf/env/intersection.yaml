# Unsignalized T-intersection, paper Table I: left turn from the side road onto the main road,
# across oncoming traffic and past crossing pedestrians. gym.make("bida/t-intersection-v0",
# config={...}) takes these keys (all but name/backend).
defaults:
  - intersection_schema
  - _self_

name: intersection
backend: highway_env
# --- Table I ---
lanes: 2                      # one lane each way on the main road (and on the side road)
lane_width: 3.5               # [m]
vehicles_count: 8             # surrounding vehicles: 6 / 8 / 10
speed_limit_kmh: 60.0         # road speed limit
sv_speed_kmh: [30.0, 60.0]    # SV desired speeds, uniform
sv_model: idm                 # SV behaviour: IDM, yielding by lane priority and to pedestrians
simulation_frequency: 20      # [Hz]
# --- decisions and the ego ---
policy_frequency: 2
duration: 30.0                # [s]
ego_speed_kmh: 20.0
ego_target_speeds_kmh: [0.0, 15.0, 30.0, 45.0, 60.0]
ego_accel_limits: [-6.0, 3.0]
ego_start_distance: 25.0      # the ego starts this far before the junction mouth [m]
exit_distance: 20.0           # success: this far into the westbound lane past the junction [m]
# --- scene ---
corner_radius: 6.0            # kerb radius; the junction mouths are lane_width + this from its centre [m]
arm_length: 200.0             # main-road arms [m]
side_length: 60.0             # side road [m]
spawn_range: [5.0, 120.0]    # SVs start this far before the junction at reset [m]
spawn_gap: 15.0               # [m]
routes:                       # relative frequency of each SV route
  eastbound: 0.35
  westbound: 0.35
  east_right_into_side: 0.1
  west_left_into_side: 0.1
  side_right_out: 0.1
pedestrians_per_crosswalk: 1  # crosswalks across the side road and the main road's west arm
pedestrian_speed: [1.0, 1.5]  # [m/s]
pedestrian_wait: [8.0, 25.0]   # wait on the kerb before crossing back [s]
crosswalk_width: 3.0          # [m]
kerb_width: 2.0               # walkway beyond the carriageway on each side [m]
pedestrian_approach_margin: 1.5  # a pedestrian this close to the carriageway, walking to it, occupies the crosswalk [m]
# --- observation and metrics ---
sensing_range: 60.0
observed_objects: 10
interaction_radius: 60.0
invasive_decel: -2.0
