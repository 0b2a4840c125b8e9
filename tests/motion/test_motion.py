"""The lower level on the real highway-env scenarios and the real CasADi solver."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
import torch
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from bida.baselines.rule import RuleDriver
from bida.envs.convert import acting_params, load_scene, scene_world
from bida.envs.scenarios.highway import HighwayScenario
from bida.envs.scenarios.intersection import IntersectionScenario
from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.scenarios.traffic import YieldingVehicle
from bida.envs.world.forecast import Forecast
from bida.errors import ConfigError
from bida.motion.closed_loop import LowerLevel, run_episode
from bida.motion.config import load_motion_config
from bida.motion.frenet import ReferencePath
from bida.motion.lattice import FrenetState, LatticePlanner, RoadUsers
from bida.motion.mpc import MPC, REUSED, bicycle_step
from tests.helpers import walking_on_the_side_crosswalk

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


def test_a_replan_finishes_the_lane_change_under_way_on_time(cfg, lane_path):
    """0.3 s into a lane change (a remainder that is none of ``end_times``), the replan (from
    the plan's state) ends it when the first plan did, on the first plan's path: the remainder
    is a candidate. Without it the replan starts a fresh manoeuvre of one of ``end_times`` and
    the lane change drifts later."""
    planner = LatticePlanner(cfg.lattice)
    first = planner.plan(
        lane_path, lane_change_start(lane_path), 0.0, SPEED, RoadUsers.none(), EGO_SIZE
    )
    period = 0.3
    assert period < first.end_time - period
    assert not np.isclose(cfg.lattice.end_times, first.end_time - period).any()
    p = first.trajectory.at(period)
    start = FrenetState.from_cartesian(
        lane_path, p["x"], p["y"], p["heading"], p["v"], p["acceleration"], p["curvature"]
    )
    replan = planner.plan(
        lane_path,
        start,
        0.0,
        SPEED,
        RoadUsers.none(),
        EGO_SIZE,
        time=period,
        continuing=first.end_time - period,
    )
    assert replan.end_time == pytest.approx(first.end_time)
    times = np.arange(period, first.end_time, cfg.lattice.dt)
    assert np.abs(replan.trajectory.at(times)["y"] - first.trajectory.at(times)["y"]).max() < 0.01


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


def test_users_beyond_the_clearance_range_change_no_plan(cfg, lane_path):
    """The clearance is capped at ``clearance_range``, and users farther than that from every
    candidate are left out of it: the plan is the one of an uncapped clearance, to the
    proximity cost beyond the range. The oncoming vehicle is 150 m off at the start and passes
    the ego within the horizon: a cut by the distance now alone would drop it, and the plan
    without it differs."""
    # x, y, heading, speed: a leader, oncoming, standing far ahead, far behind
    rows = [
        (315.0, LANE_WIDTH, 0.0, SPEED),
        (450.0, -LANE_WIDTH, np.pi, SPEED),
        (900.0, 0.0, 0.0, 0.0),
        (20.0, LANE_WIDTH, 0.0, SPEED),
    ]

    def road_users(rows: list[tuple[float, ...]]) -> RoadUsers:
        n = len(rows)
        size = np.full(n, Vehicle.LENGTH), np.full(n, Vehicle.WIDTH)
        return RoadUsers(*(np.array(column) for column in zip(*rows, strict=True)), *size)

    users = road_users(rows)
    start = lane_change_start(lane_path)

    def plan(users: RoadUsers, clearance_range: float):
        lattice = replace(cfg.lattice, clearance_range=clearance_range)
        return LatticePlanner(lattice).plan(lane_path, start, 0.0, SPEED, users, EGO_SIZE)

    capped, uncapped = plan(users, cfg.lattice.clearance_range), plan(users, 1e9)
    assert capped.feasible
    assert capped.cost == pytest.approx(uncapped.cost, abs=1e-3)
    assert np.array_equal(capped.trajectory.y, uncapped.trajectory.y)
    without_oncoming = road_users([rows[0], *rows[2:]])
    assert abs(plan(without_oncoming, 1e9).cost - capped.cost) > 0.1


def test_a_lane_change_behind_a_slower_leader_follows_it_instead_of_falling_back(lane_path):
    """The target lane's leader, 21 m ahead, drives 6 m/s below the ego and 9 below the target
    speed: every end speed around the target closes on it within the horizon. Without
    following the planner falls back to braking in a lane; with it the lane change is a
    regular plan that slows to the leader's speed and stays behind it."""
    leader = RoadUsers(*(np.array([v]) for v in (321.0, LANE_WIDTH, 0.0, 24.0, 5.0, 2.0)))
    start = lane_change_start(lane_path)
    plans = {
        follow: LatticePlanner(load_motion_config(lattice={"follow_leader": follow}).lattice).plan(
            lane_path, start, 0.0, 33.3, leader, EGO_SIZE
        )
        for follow in (False, True)
    }
    assert plans[False].tier in ("comfort", "emergency")
    assert plans[False].rejected["collision"] == plans[False].candidates
    follow = plans[True]
    assert follow.tier == "regular"
    tr = follow.trajectory
    assert abs(tr.y[-1] - LANE_WIDTH) <= 0.25 + 1e-9  # in the target lane
    assert tr.v[-1] <= 24.0 + max(load_motion_config().lattice.speed_offsets) + 1e-6
    gap = 321.0 + 24.0 * (tr.t - tr.t[0]) - tr.x  # centre to centre, the leader at 24 m/s
    assert gap.min() > Vehicle.LENGTH


@pytest.mark.parametrize("gap", [25.0, 8.0])
def test_the_decided_speed_is_held_while_a_fail_safe_brake_is_left(cfg, lane_path, gap):
    """A leader 6 m/s slower, `gap` m ahead (bumper to bumper), the target speed the ego's.
    At 25 m holding the speed meets it in ~4 s, but braking at comfort_decel after the next
    decision (0.5 s) still stops short of it: with the commit time the plan holds the speed,
    checked over the whole horizon it slows at once. At 8 m the brake would not be in time:
    the plan slows at once either way."""
    start = FrenetState.from_cartesian(lane_path, 300.0, LANE_WIDTH, 0.0, SPEED, 0.0, 0.0)
    leader = RoadUsers(
        *(np.array([v]) for v in (300.0 + Vehicle.LENGTH + gap, LANE_WIDTH, 0.0, 24.0, 5.0, 2.0))
    )
    planner = LatticePlanner(cfg.lattice)
    plans = {
        commit: planner.plan(
            lane_path, start, 0.0, SPEED, leader, EGO_SIZE, lateral=False, commit=commit
        )
        for commit in (None, 0.5)
    }
    assert all(p.tier == "regular" for p in plans.values())
    speed = {commit: float(p.trajectory.at(0.5)["v"]) for commit, p in plans.items()}
    assert speed[None] < SPEED - 0.3
    if gap == 25.0:
        assert plans[None].rejected["collision"] > plans[0.5].rejected["collision"]
        assert speed[0.5] > SPEED - 0.1
    else:
        assert speed[0.5] < SPEED - 0.3


def test_candidates_that_leave_the_carriageway_are_rejected(cfg, lane_path):
    """An edge 1.2 m beside the lane's centre plus the margin: the end offset sampled towards
    it (-0.25 m) puts a corner of the 2 m wide ego within the margin, the others do not."""
    start = FrenetState.from_cartesian(lane_path, 300.0, LANE_WIDTH, 0.0, SPEED, 0.0, 0.0)
    planner = LatticePlanner(cfg.lattice)
    margin = cfg.lattice.road_edge_margin
    free = planner.plan(lane_path, start, 0.0, SPEED, RoadUsers.none(), EGO_SIZE)
    edged = planner.plan(
        lane_path, start, 0.0, SPEED, RoadUsers.none(), EGO_SIZE, edges=(-1.2 - margin, 10.0)
    )
    assert free.rejected["road_edge"] == 0
    per_offset = edged.candidates // len(cfg.lattice.lateral_offsets)
    assert edged.rejected["road_edge"] == per_offset  # every candidate ending at -0.25 m
    lowest = edged.trajectory.y - LANE_WIDTH - Vehicle.WIDTH / 2
    assert edged.tier == "regular" and lowest.min() >= -1.2 - 1e-9


def test_a_lane_change_into_the_outer_lane_keeps_its_margin_from_the_edge(cfg):
    """Replanning a lane change into the outer lane under way (2.4 m to go at 3 m/s sideways)
    with a faster target speed, which the remainder's 1.5 s cannot reach: the slower
    candidates overshoot the lane's centre, and without the margin the plan kept grazes the
    carriageway's edge (4 cm), which the MPC's tracking error then crosses."""
    lane = StraightLane([0.0, 0.0], [2000.0, 0.0], width=LANE_WIDTH)
    path = ReferencePath.from_lanes([lane], cfg.lattice.path_spacing)
    start = FrenetState(300.0, 19.4, -2.6, 2.389, -3.0, 0.0)
    edges = (-LANE_WIDTH / 2, 4.5 * LANE_WIDTH)
    lowest = {}
    for margin in (0.0, cfg.lattice.road_edge_margin):
        planner = LatticePlanner(replace(cfg.lattice, road_edge_margin=margin))
        plan = planner.plan(
            path, start, 0.0, 25.0, RoadUsers.none(), EGO_SIZE, continuing=1.5, edges=edges
        )
        assert plan.tier == "regular"
        tr = plan.trajectory
        reach = Vehicle.WIDTH / 2 * np.cos(tr.heading) + Vehicle.LENGTH / 2 * np.abs(
            np.sin(tr.heading)
        )
        lowest[margin] = float((tr.y - reach).min())
    assert lowest[0.0] - edges[0] < 0.1  # the case this test is about
    assert lowest[cfg.lattice.road_edge_margin] >= edges[0] + cfg.lattice.road_edge_margin - 1e-9


def test_target_speed_zero_with_a_stop_line_stops_at_or_before_it(cfg, lane_path):
    lat = cfg.lattice
    start = FrenetState.from_cartesian(lane_path, 300.0, LANE_WIDTH, 0.0, 5.0, 0.0, 0.0)
    line = 315.0
    result = LatticePlanner(lat).plan(
        lane_path, start, 0.0, 0.0, RoadUsers.none(), EGO_SIZE, lateral=False, stop=line
    )
    assert result.feasible and result.tier == "regular"
    front = result.trajectory.x + EGO_SIZE[0] / 2
    assert front.max() <= line - lat.stop_margin + 1e-6
    assert front[-1] >= line - lat.stop_margin - max(lat.stop_offsets) - 1e-6  # at the line
    assert result.trajectory.v[-1] == pytest.approx(0.0, abs=1e-6)
    assert np.all(np.diff(result.trajectory.x) >= -1e-9)  # never backwards
    # a line the ego can no longer stop before: the plan is the fallback stop beyond it
    late = LatticePlanner(lat).plan(
        lane_path, start, 0.0, 0.0, RoadUsers.none(), EGO_SIZE, lateral=False, stop=303.0
    )
    assert late.tier == "comfort" and late.rejected["stop_line"] > 0  # it brakes gently
    assert late.trajectory.v[-1] == pytest.approx(0.0, abs=1e-6)


def test_emergency_stop_when_no_regular_plan_is_safe(cfg, lane_path):
    # a standing vehicle 45 m ahead at 20 m/s: no velocity-keeping candidate stops in time
    # (speed_reach), a full stop at -6 m/s^2 (33 m) does
    lat = cfg.lattice
    start = FrenetState.from_cartesian(lane_path, 300.0, LANE_WIDTH, 0.0, 20.0, 0.0, 0.0)
    ahead = standing([345.0], [LANE_WIDTH])
    result = LatticePlanner(lat).plan(lane_path, start, 0.0, 20.0, ahead, EGO_SIZE)
    assert result.feasible and result.tier == "emergency"
    assert result.rejected["collision"] == result.candidates
    tr = result.trajectory
    assert tr.v[-1] == pytest.approx(0.0, abs=1e-6)
    assert tr.acceleration.min() >= lat.accel_limits[0] - 1e-6
    assert tr.x.max() + EGO_SIZE[0] / 2 < 345.0 - EGO_SIZE[0] / 2 - lat.safety_margin


def test_an_emergency_stop_is_found_in_the_middle_of_a_lane_change(cfg, lane_path):
    # as above, the ego 1.5 m short of the lane's centre and turning into it (a lane change
    # under way): the lane keeping's lateral deceleration adds to the braking, so the ego's
    # speed falls a little faster than -6 m/s^2 along the way; the emergency stop must still
    # be found (it was rejected by the acceleration limit, and the plan was "none")
    lat = cfg.lattice
    start = FrenetState.from_cartesian(lane_path, 300.0, LANE_WIDTH - 1.5, 0.06, 20.0, 0.0, 0.0)
    ahead = standing([345.0], [LANE_WIDTH])
    result = LatticePlanner(lat).plan(lane_path, start, 0.0, 20.0, ahead, EGO_SIZE)
    assert result.feasible and result.tier == "emergency"
    tr = result.trajectory
    assert tr.acceleration.min() < lat.accel_limits[0] - 1e-3  # the case this test is about
    assert tr.v[-1] == pytest.approx(0.0, abs=1e-6)
    assert tr.y[-1] == pytest.approx(LANE_WIDTH, abs=0.05)
    assert tr.x.max() + EGO_SIZE[0] / 2 < 345.0 - EGO_SIZE[0] / 2 - lat.safety_margin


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


def bound_binding_problems(n: int) -> dict[str, tuple]:
    """(state, reference, previous controls) where a bound of the MPC binds: the speed's at a
    standstill before a line, the steering rate's in an abrupt lane change, the braking limit's
    for a stop from 30 m/s within a second."""
    t = 0.1 * np.arange(n + 1)
    line = np.stack([np.full(n + 1, 10.0), np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)], 1)
    jump = np.stack(
        [100.0 + SPEED * t, np.full(n + 1, 3.5), np.zeros(n + 1), np.full(n + 1, SPEED)], 1
    )
    stop = np.stack(
        [
            200.0 + np.minimum(SPEED * t - 15.0 * t**2, 15.0),
            np.zeros(n + 1),
            np.zeros(n + 1),
            np.maximum(SPEED - 30.0 * t, 0.0),
        ],
        axis=1,
    )
    return {
        "standstill": (np.array([10.2, 0.0, 0.0, 0.0]), line, (-2.0, 0.05)),
        "lane change": (np.array([100.0, 0.0, 0.0, SPEED]), jump, (0.0, 0.0)),
        "stop": (np.array([200.0, 0.0, 0.0, SPEED]), stop, (0.0, 0.0)),
    }


@pytest.mark.parametrize("case", ["standstill", "lane change", "stop"])
def test_the_mpcs_qp_solvers_agree_where_bounds_bind(cfg, case):
    """HPIPM (the default, over the problem's stages) and qrqp (active set, on the sparse QP)
    solve the same problem: the same controls where the speed, steering-rate and braking bounds
    are active, as they are at a standstill, in a sharp change and in a hard stop."""
    state, reference, previous = bound_binding_problems(cfg.mpc.horizon)[case]
    solved = {
        qp: MPC(load_motion_config(mpc={"qpsol": qp}).mpc).solve(
            state, reference, previous, period=0.05, warm=False
        )
        for qp in ("hpipm", "qrqp")
    }
    for result in solved.values():
        assert result.success, result.status
    hpipm, qrqp = solved["hpipm"], solved["qrqp"]
    assert np.abs(hpipm.controls - qrqp.controls).max() < 1e-4
    assert np.abs(hpipm.predicted - qrqp.predicted).max() < 1e-4
    mpc = cfg.mpc
    binding = {
        "standstill": hpipm.predicted[1:, 3].max() < 1e-6,  # held at 0 by the speed's bound
        "lane change": abs(hpipm.steering - previous[1]) > mpc.max_steering_rate * 0.05 - 1e-6,
        "stop": hpipm.controls[:, 0].min() < mpc.accel_limits[0] + 1e-6,
    }
    assert binding[case]


def test_a_problem_posed_again_reuses_its_solution_and_a_changed_one_is_solved(cfg):
    """A standing ego before its line poses one problem step after step: solved once, reused
    (where it stands, for the problem is posed relative to it), and solved anew once any input
    moves by more than the tolerance or a cold solve is asked for."""
    state, reference, previous = bound_binding_problems(cfg.mpc.horizon)["standstill"]
    mpc = MPC(cfg.mpc)
    first = mpc.solve(state, reference, previous, period=0.05)
    again = mpc.solve(state, reference, previous, period=0.05)
    assert first.success and first.status != REUSED and first.iterations >= 1
    assert again.status == REUSED and again.iterations == 0
    assert np.array_equal(again.controls, first.controls)
    moved = np.array([5.0, -2.0, 0.0, 0.0])
    there = mpc.solve(state + moved, reference + moved, previous, period=0.05)
    assert there.status == REUSED
    assert np.allclose(there.predicted, first.predicted + moved, atol=1e-12)
    nudged = reference.copy()
    nudged[:, 0] += 1e-6
    assert mpc.solve(state, nudged, previous, period=0.05).status != REUSED
    assert mpc.solve(state, nudged, previous, period=0.1).status != REUSED  # another rate bound
    assert mpc.solve(state, nudged, previous, period=0.1, warm=False).status != REUSED


def test_mpc_config_is_validated():
    with pytest.raises(ConfigError) as error:
        load_motion_config(mpc={"horizon": 0})
    assert "horizon" in str(error.value)
    with pytest.raises(ConfigError):
        load_motion_config(lattice={"curve_lateral_accel": 9.0})
    for braking in (-1.0, 7.0):  # braking beyond the acceleration limits' -6 m/s^2 too
        with pytest.raises(ConfigError, match="curve_braking"):
            load_motion_config(lattice={"curve_braking": braking})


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
    env = IntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0})
    trace = run_episode(env, RuleDriver(), LowerLevel(cfg), seed=0)
    assert trace.outcome == "success"
    arc = env.road.network.get_lane(env.junction.ego_route[1])
    on_arc = [arc.on_lane(np.array([r.x, r.y]), margin=0.0) for r in trace.steps]
    assert sum(on_arc) > 20  # it did drive the arc
    assert np.abs(trace.column("lateral_error")).max() < 0.1
    # the curvature of highway-env's arc jumps at its ends; the steering rate bound lags there
    assert np.abs(trace.column("heading_error")).max() < 0.25
    assert not trace.column("fallback").any()


def test_the_ego_approaches_the_turn_at_speed_and_slows_down_before_it(cfg):
    """The turn's speed caps the approach only as far as braking to it requires: with
    ``curve_braking=0`` the ego crawls at the arc's speed from the moment the arc comes into
    reach, and passes later."""

    def turn(braking: float):
        """The episode, the arc, and the fastest speeds before and on it."""
        env = IntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0})
        motion = replace(cfg, lattice=replace(cfg.lattice, curve_braking=braking))
        trace = run_episode(env, RuleDriver(), LowerLevel(motion), seed=0)
        arc = env.road.network.get_lane(env.junction.ego_route[1])
        on_arc = np.array([arc.on_lane(np.array([r.x, r.y]), margin=0.0) for r in trace.steps])
        speed = trace.column("speed")
        return trace, arc, speed[: np.argmax(on_arc)].max(), speed[on_arc].max()

    crawl, arc, crawl_approach, _ = turn(0.0)
    timely, _, approach, on_turn = turn(cfg.lattice.curve_braking)
    curve_speed = np.sqrt(cfg.lattice.curve_lateral_accel * arc.radius)
    assert crawl.outcome == timely.outcome == "success"
    assert crawl_approach < curve_speed + 0.3 < approach - 1.0
    assert on_turn**2 / arc.radius < cfg.lattice.max_lateral_accel
    assert timely.task_time < crawl.task_time - 0.4


def test_a_slower_target_speed_is_reached_within_two_seconds(cfg):
    env = empty_highway_at(SPEED * 3.6)
    lower = LowerLevel(cfg)
    lower.attach(env)
    index = env.action_type.actions_indexes
    env.step(index["SLOWER"])
    target = float(env.vehicle.target_speed)
    assert target < SPEED - 1.0
    planned = lower.last_plan.end_time  # the replans keep to it
    for _ in range(4):
        env.step(index["IDLE"])
    trace = lower.trace
    reached = trace.column("t")[np.abs(trace.column("speed") - target) < 0.1]
    assert planned <= 2.0
    assert len(reached) and reached[0] <= planned + 0.25  # the MPC's lag: a few steps


def test_the_ego_stops_at_the_line_of_an_occupied_crosswalk_then_goes(cfg):
    env = IntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 1})
    env.reset(seed=0)
    walkers = {
        cw.name: Pedestrian(env.road, cw, 0.0, speed=1.2, forward=True, waits=[60.0])
        for cw in env.crosswalks
    }
    for other in walkers.values():
        other.wait = 60.0  # on their kerbs the whole episode
    side = next(cw for cw in env.crosswalks if cw.name == "side")
    walker = Pedestrian(env.road, side, side.length / 2, speed=1.2, forward=True, waits=[60.0])
    walker.wait = 8.0  # stands on the carriageway, in the ego's way, for 8 s
    walkers["side"] = walker
    env.road.pedestrians[:] = list(walkers.values())
    lower = LowerLevel(cfg)
    lower.attach(env)
    driver, line, lat = RuleDriver(), env.wait_line(), cfg.lattice
    slower = env.action_type.actions_indexes["SLOWER"]
    fronts, info, done = [], {}, False
    while not done:  # target speed 0 while the pedestrian is on the road, then the rule driver
        action = slower if walker.on_carriageway else driver(env)
        _, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if walker.on_carriageway:
            fronts.append(env.route_progress()[0] + env.vehicle.LENGTH / 2)
    assert max(fronts) <= line  # at or before the stop line (stop_margin absorbs tracking) ...
    assert fronts[-1] >= line - lat.stop_margin - max(lat.stop_offsets) - 0.5  # ... not short
    assert lower.trace.column("speed")[: 10 * len(fronts)].min() < 0.05  # it stood there
    assert info["success"] and not info["crashed"] and not info["no_feasible_plan"]
    assert lower.trace.plan_tiers["comfort"] == lower.trace.plan_tiers["emergency"] == 0


def test_no_feasible_plan_is_the_scenarios_outcome(cfg):
    env = empty_highway_at(SPEED * 3.6)
    lane = env.vehicle.lane_index
    x0 = env.vehicle.position[0]
    for i in range(env.params.lanes):
        road_lane = env.road.network.get_lane((lane[0], lane[1], i))
        blocker = IDMVehicle(env.road, road_lane.position(x0 + 20.0, 0.0), 0.0, 0.0, target_speed=0)
        blocker.enable_lane_change = False
        env.road.vehicles.append(blocker)
    lower = LowerLevel(cfg)
    lower.attach(env)
    _, reward, terminated, _, info = env.step(env.action_type.actions_indexes["IDLE"])
    assert info["no_feasible_plan"] and terminated
    assert info["reward_success"] == env.params.reward.no_feasible_plan_value
    assert not lower.last_plan.feasible
    assert lower.trace.steps[0].fallback  # the ego brakes along its lane
    assert lower.trace.steps[0].acceleration == cfg.mpc.fallback_decel


def idm_car(env, lane_index, x: float, speed: float) -> IDMVehicle:
    """An IDM vehicle keeping `lane_index` at `speed`, its centre at `x` along the lane."""
    lane = env.road.network.get_lane(lane_index)
    car = IDMVehicle(
        env.road,
        lane.position(x, 0.0),
        0.0,
        speed,
        target_lane_index=lane_index,
        target_speed=speed,
    )
    car.enable_lane_change = False
    env.road.vehicles.append(car)
    return car


@pytest.mark.parametrize("prediction", ["cv", "interactive"])
def test_a_cut_in_that_only_a_reacting_follower_allows(prediction):
    # 25 m/s, a standing car 52 m ahead (a -6 m/s^2 stop ends inside it), a follower in the
    # next lane 12 m behind at 30 m/s: at constant velocity the follower runs into every lane
    # change and every stop; reacting to the ego (IDM), it brakes and the lane change is safe
    env = empty_highway_at(90.0)
    ego = env.vehicle
    lane, x0 = ego.lane_index, ego.position[0]
    other = (lane[0], lane[1], lane[2] - 1 if lane[2] > 0 else lane[2] + 1)
    idm_car(env, lane, x0 + 52.0, 0.0)
    follower = idm_car(env, other, x0 - 12.0, 30.0)
    lower = LowerLevel(load_motion_config(prediction=prediction))
    lower.attach(env)
    index = env.action_type.actions_indexes
    change = index["LANE_LEFT" if other[2] < lane[2] else "LANE_RIGHT"]
    info, speeds = {}, []
    for k in range(8):
        _, _, terminated, truncated, info = env.step(change if k == 0 else index["IDLE"])
        speeds.append(follower.speed)
        if terminated or truncated:
            break
    if prediction == "cv":
        assert info["no_feasible_plan"] and lower.trace.plan_tiers["none"] == 1
        return
    assert not info["no_feasible_plan"] and not info["crashed"]
    assert ego.lane_index[2] == other[2] and len(speeds) == 8
    assert min(speeds) < 29.0  # the follower did brake for the ego
    assert lower.trace.plan_tiers["none"] == 0


@pytest.mark.parametrize("prediction", ["cv", "interactive"])
def test_a_vehicle_turning_into_the_side_road_is_predicted_along_its_turn(prediction):
    # the ego 7 m before the side road's end at 3 m/s; a vehicle on its left turn into the side
    # road, which it takes running up to 0.65 m wide of the arc (highway-env's lane keeping): at
    # constant velocity its straight line crosses the ego's lane; the interactive prediction
    # puts it where highway-env drives it, within 0.25 m over three seconds, and the planner
    # never gives up (it holds its speed in the plans that pass the vehicle too closely)
    env = IntersectionScenario(
        config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0, "duration": 12}
    )
    env.reset(seed=0)
    ego = env.vehicle
    ego.position = env.road.network.get_lane(("S", "Sj", 0)).position(53.0, 0.0)
    ego.speed = 3.0
    route = [("Ej", "Sj", 0), ("Sj", "S", 0)]
    arc = env.road.network.get_lane(route[0])
    turning = YieldingVehicle(
        env.road, arc.position(4.0, 0.0), arc.heading_at(4.0), 8.0, target_speed=8.0, route=route
    )
    turning.destination_lane, turning.enable_lane_change = route[-1], False
    env.road.vehicles.append(turning)
    world = scene_world(env)
    load_scene(world, env)
    # the interactive prediction of the turning vehicle (column 0), beside an ego at rest
    still = [torch.full((1, 13), float(v)) for v in (*ego.position, ego.heading, 0.0)]
    predicted = Forecast(world).roll(*still, 0.25)
    # compared beside an ego at rest: plans without the fail-safe slow the ego for the vehicle
    # sooner; with it the ego passes faster and the vehicle brakes more for it (beside the ego
    # as it drove the forecast is further off still: it reacts more strongly to a moving ego
    # than highway-env does, a known gap of the reactive prediction)
    lower = LowerLevel(load_motion_config(prediction=prediction, lattice={"fail_safe": False}))
    lower.attach(env)
    info, errors = {}, []
    for k in range(8):
        _, _, terminated, truncated, info = env.step(env.action_type.actions_indexes["IDLE"])
        assert not (terminated or truncated)
        if k < 6:  # three seconds: the forecast's 0.25 s steps at every decision
            at = (predicted.x[0, 0, 2 * k + 2], predicted.y[0, 0, 2 * k + 2])
            errors.append(float(np.linalg.norm(np.array(at, dtype=float) - turning.position)))
    assert turning.lane_index[:2] == ("Sj", "S")  # it did turn into the side road
    assert not info["crashed"]
    tiers = lower.trace.plan_tiers
    assert tiers["none"] == 0
    if prediction == "cv":
        assert tiers["comfort"] + tiers["emergency"] >= 1
    else:
        assert max(errors) < 0.25


def manoeuvre_figures(command: str, capsys) -> list[tuple[float, float]]:
    """(seconds, peak lateral acceleration) per lower level from ``python -m bida.motion
    <command>``: highway-env's controllers first, planner + MPC second."""
    from bida.motion.__main__ import main

    main([command])
    lines = capsys.readouterr().out.splitlines()
    seconds = [float(re.search(r"([\d.]+) s\b", line).group(1)) for line in lines]
    peaks = [float(re.search(r"acceleration ([\d.]+)", line).group(1)) for line in lines]
    return list(zip(seconds, peaks, strict=True))


@pytest.mark.parametrize("command", ["lane-change", "left-turn"])
def test_the_planned_manoeuvres_are_slower_than_highway_envs_within_the_limits(command, capsys):
    """highway-env's controllers cross the lane line sooner and turn sooner, far beyond the
    lateral acceleration the planner keeps to."""
    (direct, direct_peak), (planned, planned_peak) = manoeuvre_figures(command, capsys)
    limit = load_motion_config().lattice.max_lateral_accel
    assert direct < planned
    assert planned_peak <= limit + 0.5 < direct_peak


def test_the_closed_loops_search_plans_without_the_decision_levels_crosswalk_stops(cfg):
    # the planner + MPC drive the ego, not the decision level's speed controller: the world
    # the search plans in must not stop the ego for busy crosswalks either
    env = walking_on_the_side_crosswalk(stops=True)
    assert acting_params(env).ego_crosswalk_stops and scene_world(env).p.ego_crosswalk_stops
    LowerLevel(cfg).attach(env)
    assert not acting_params(env).ego_crosswalk_stops
    assert not scene_world(env).p.ego_crosswalk_stops
    assert env.unwrapped.params.ego_crosswalk_stops  # the scenario's own config is unchanged
