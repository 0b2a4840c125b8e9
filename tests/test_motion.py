"""The lower level on the real highway-env scenarios and the real CasADi solver."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from bida.baselines.rule import RuleDriver
from bida.envs.highway import HighwayScenario
from bida.envs.intersection import TIntersectionScenario
from bida.errors import ConfigError
from bida.motion.closed_loop import LowerLevel, run_episode
from bida.motion.config import load_motion_config
from bida.motion.frenet import ReferencePath
from bida.motion.lattice import FrenetState, LatticePlanner, RoadUsers
from bida.motion.mpc import MPC, bicycle_step

LANE_WIDTH = 3.5
SPEED = 30.0
EGO_SIZE = (Vehicle.LENGTH, Vehicle.WIDTH)


@pytest.fixture(scope="module")
def cfg():
    return load_motion_config()


@pytest.fixture(scope="module")
def lane_path(cfg) -> ReferencePath:
    lane = StraightLane([0.0, LANE_WIDTH], [2000.0, LANE_WIDTH], width=LANE_WIDTH)
    return ReferencePath.from_lanes([lane], cfg.lattice.path_spacing)


def lane_change_start(path: ReferencePath) -> FrenetState:
    """At 30 m/s on the lane next to `path` (y = 0), heading along it."""
    return FrenetState.from_cartesian(path, 300.0, 0.0, 0.0, SPEED, 0.0, 0.0)


def standing(xs: list[float], ys: list[float]) -> RoadUsers:
    n = len(xs)
    return RoadUsers(
        np.array(xs, float),
        np.array(ys, float),
        np.zeros(n),
        np.zeros(n),
        np.full(n, Vehicle.LENGTH),
        np.full(n, Vehicle.WIDTH),
    )


# --- planner ---------------------------------------------------------------------------------
def test_lane_change_plan_is_continuous_and_within_limits(cfg, lane_path):
    result = LatticePlanner(cfg.lattice).plan(
        lane_path, lane_change_start(lane_path), 0.0, SPEED, RoadUsers.none(), EGO_SIZE
    )
    assert result.feasible
    tr, lat = result.trajectory, cfg.lattice
    dt = np.diff(tr.t)
    assert np.allclose(dt, lat.dt)
    # continuity: no step larger than the quantity's bounded rate allows
    assert np.abs(np.diff(tr.x) / dt).max() <= lat.max_speed
    assert np.abs(np.diff(tr.y) / dt).max() <= lat.max_speed
    assert np.abs(np.diff(tr.v) / dt).max() <= max(np.abs(lat.accel_limits)) + 1e-6
    assert np.abs(np.diff(tr.acceleration)).max() < 0.5
    # bounds
    assert tr.v.max() <= lat.max_speed and tr.v.min() >= 0
    assert lat.accel_limits[0] <= tr.acceleration.min() <= tr.acceleration.max()
    assert tr.acceleration.max() <= lat.accel_limits[1]
    assert np.abs(tr.curvature).max() <= lat.max_curvature
    assert (tr.v**2 * np.abs(tr.curvature)).max() <= lat.max_lateral_accel
    # it starts where the ego is and ends in the target lane, without overshooting it
    assert tr.x[0] == pytest.approx(300.0) and tr.y[0] == pytest.approx(0.0, abs=1e-9)
    assert abs(tr.y[-1] - LANE_WIDTH) <= max(np.abs(lat.lateral_offsets)) + 1e-9
    assert tr.y.max() <= LANE_WIDTH + max(lat.lateral_offsets) + 1e-9


def test_planner_reports_no_feasible_plan_when_every_end_state_is_blocked(cfg, lane_path):
    # a wall of standing vehicles 20 m ahead across both lanes: nothing stops in time at 30 m/s
    wall = standing([320.0, 320.0, 320.0], [0.0, LANE_WIDTH, 2 * LANE_WIDTH])
    result = LatticePlanner(cfg.lattice).plan(
        lane_path, lane_change_start(lane_path), 0.0, SPEED, wall, EGO_SIZE
    )
    assert not result.feasible and result.trajectory is None
    assert result.rejected["collision"] == result.candidates > 0


def test_planner_avoids_the_blocked_candidates_only(cfg, lane_path):
    # a vehicle in the target lane 30 m ahead, as fast as the ego: close, but not in the way
    ahead = RoadUsers(*(np.array([v]) for v in (330.0, LANE_WIDTH, 0.0, SPEED, 5.0, 2.0)))
    planner = LatticePlanner(cfg.lattice)
    start = lane_change_start(lane_path)
    free = planner.plan(lane_path, start, 0.0, SPEED, RoadUsers.none(), EGO_SIZE)
    near = planner.plan(lane_path, start, 0.0, SPEED, ahead, EGO_SIZE)
    assert near.feasible and near.cost > free.cost  # proximity costs


# --- MPC ---------------------------------------------------------------------------------------
def test_mpc_model_is_highway_env_bicycle():
    road = Road(RoadNetwork.straight_road_network(lanes=1))
    vehicle = Vehicle(road, [10.0, 2.0], heading=0.3, speed=12.0)
    vehicle.act({"acceleration": 1.5, "steering": 0.2})
    expected = bicycle_step(np.array([10.0, 2.0, 0.3, 12.0]), [1.5, 0.2], 0.05)
    vehicle.step(0.05)
    got = np.array([*vehicle.position, vehicle.heading, vehicle.speed])
    assert np.allclose(got, expected, atol=1e-12)


def test_mpc_failure_falls_back_without_raising(cfg):
    state = np.array([0.0, 0.0, 0.0, 20.0])
    n = cfg.mpc.horizon
    reference = np.stack(
        [20.0 * 0.1 * np.arange(n + 1), np.full(n + 1, 3.5), np.zeros(n + 1), np.full(n + 1, 20.0)],
        axis=1,
    )
    stuck = MPC(load_motion_config(mpc={"max_iter": 0}).mpc)
    result = stuck.solve(state, reference, (0.0, 0.1), hold_steering=-0.5, period=0.05)
    assert result.fallback and not result.success
    assert result.acceleration == cfg.mpc.fallback_decel
    rate = cfg.mpc.max_steering_rate * 0.05
    assert result.steering == pytest.approx(0.1 - rate)  # towards hold_steering, rate-limited
    bad = reference.copy()
    bad[3, 1] = np.nan
    ill = MPC(cfg.mpc).solve(state, bad)
    assert ill.fallback and ill.status == "non-finite input"
    short = MPC(cfg.mpc).solve(state, reference[:-1])
    assert short.fallback and short.status == "bad shape"
    stopped = MPC(cfg.mpc).fallback(np.array([0, 0, 0, 0.1]), (0.0, 0.0), 0.0, 0.05, "test")
    assert stopped.acceleration == pytest.approx(-2.0)  # brakes to a stop, not into reverse


def test_mpc_config_is_validated():
    with pytest.raises(ConfigError) as error:
        load_motion_config(mpc={"horizon": 0})
    assert "horizon" in str(error.value)
    with pytest.raises(ConfigError):
        load_motion_config(lattice={"curve_lateral_accel": 9.0})


# --- closed loop on highway-env --------------------------------------------------------------
def empty_highway_at(speed_kmh: float) -> HighwayScenario:
    targets = [60.0, 75.0, 90.0, speed_kmh, 120.0]
    env = HighwayScenario(
        config={"vehicles_count": 0, "ego_speed_kmh": speed_kmh, "ego_target_speeds_kmh": targets}
    )
    env.reset(seed=0)
    return env


def test_mpc_tracks_a_lane_change_at_30_mps_on_highway_env(cfg):
    env = empty_highway_at(SPEED * 3.6)
    lower = LowerLevel(cfg)
    lower.attach(env)
    start_lane = env.vehicle.lane_index[2]
    action = "LANE_RIGHT" if start_lane < env.params.lanes - 1 else "LANE_LEFT"
    step = 1 if action == "LANE_RIGHT" else -1
    target_y = (start_lane + step) * LANE_WIDTH
    index = env.action_type.actions_indexes
    env.step(index[action])
    for _ in range(11):
        _, _, terminated, truncated, info = env.step(index["IDLE"])
    trace = lower.trace
    y = trace.column("y")
    assert env.vehicle.lane_index[2] == start_lane + step
    assert abs(y[-1] - target_y) < 0.05
    assert np.abs(trace.column("lateral_error")).max() < 0.1
    assert np.abs(trace.column("heading_error")).max() < 0.02
    assert step * (y - target_y).max() < 0.05  # no overshoot of the target lane's centre
    assert abs(trace.column("speed") - SPEED).max() < 1.0
    assert not trace.column("fallback").any()
    assert not info["crashed"] and not info["no_feasible_plan"]


def test_mpc_tracks_the_left_turn_at_the_t_intersection(cfg):
    env = TIntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0})
    trace = run_episode(env, RuleDriver(), LowerLevel(cfg), seed=0)
    assert trace.outcome == "success"
    arc = env.road.network.get_lane(env.junction.ego_route[1])
    on_arc = [arc.on_lane(np.array([r.x, r.y]), margin=0.0) for r in trace.steps]
    assert sum(on_arc) > 20  # it did drive the arc
    assert np.abs(trace.column("lateral_error")).max() < 0.1
    # the curvature of highway-env's arc jumps at its ends; the steering rate bound lags there
    assert np.abs(trace.column("heading_error")).max() < 0.25
    assert not trace.column("fallback").any()


def test_no_feasible_plan_is_the_scenarios_outcome(cfg):
    env = empty_highway_at(SPEED * 3.6)
    lane = env.vehicle.lane_index
    x0 = env.vehicle.position[0]
    for i in range(env.params.lanes):
        road_lane = env.road.network.get_lane((lane[0], lane[1], i))
        blocker = Vehicle(env.road, road_lane.position(x0 + 20.0, 0.0), 0.0, 0.0)
        env.road.vehicles.append(blocker)
    lower = LowerLevel(cfg)
    lower.attach(env)
    _, reward, terminated, _, info = env.step(env.action_type.actions_indexes["IDLE"])
    assert info["no_feasible_plan"] and terminated
    assert info["reward_success"] == env.params.reward.no_feasible_plan_value
    assert not lower.last_plan.feasible
    assert lower.trace.steps[0].fallback  # the ego brakes along its lane
    assert lower.trace.steps[0].acceleration == cfg.mpc.fallback_decel
