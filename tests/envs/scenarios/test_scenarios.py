"""The two scenarios against the paper's Table I, their tasks, pedestrians and seeding."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import bida.envs  # noqa: F401  (registers the gymnasium ids)
from bida.baselines.rule import RuleDriver
from bida.envs.scenarios.traffic import YieldingVehicle
from bida.errors import ConfigError
from tests.helpers import drive, place_ego, put_on_lane, standing_pedestrian

KMH = 1 / 3.6


def lanes_of(env):
    return [
        ((a, b, i), lane)
        for a, to in env.road.network.graph.items()
        for b, lanes in to.items()
        for i, lane in enumerate(lanes)
    ]


def surrounding(env):
    return [v for v in env.road.vehicles if v is not env.vehicle]


@pytest.mark.parametrize("count", [10, 20, 30])
def test_highway_matches_table_one(count):
    env = gym.make("bida/highway-v0", config={"vehicles_count": count})
    env.reset(seed=count)
    u = env.unwrapped
    lanes = lanes_of(u)
    assert len(lanes) == 5
    assert all(lane.width_at(0.0) == 3.5 for _, lane in lanes)
    ys = sorted(lane.position(0.0, 0.0)[1] for _, lane in lanes)
    assert np.allclose(np.diff(ys), 3.5)
    assert all(lane.speed_limit == pytest.approx(120 * KMH) for _, lane in lanes)
    svs = surrounding(u)
    assert len(svs) == count
    speeds = np.array([v.target_speed for v in svs])  # desired speeds
    assert speeds.min() >= 80 * KMH and speeds.max() <= 120 * KMH
    assert all(v.enable_lane_change for v in svs)  # IDM + MOBIL
    assert u.config["simulation_frequency"] == 20
    env.step(1)
    assert u.steps == 20 // u.config["policy_frequency"]
    assert env.action_space.n == 5
    assert set(u.action_names.values()) == {"LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER"}
    assert 1 <= abs(u.target_lane - u.vehicle.lane_index[2]) <= 2


@pytest.mark.parametrize("count", [6, 8, 10])
def test_intersection_matches_table_one(count):
    env = gym.make("bida/t-intersection-v0", config={"vehicles_count": count})
    env.reset(seed=count)
    u = env.unwrapped
    net = u.road.network
    main = [net.get_lane(("W", "Wj", 0)), net.get_lane(("Wj", "W", 0))]
    assert {round(lane.position(10.0, 0.0)[1], 2) for lane in main} == {1.75, -1.75}
    assert all(lane.width_at(0.0) == 3.5 for _, lane in lanes_of(u))
    assert all(lane.speed_limit == pytest.approx(60 * KMH) for _, lane in lanes_of(u))
    svs = surrounding(u)
    assert len(svs) == count
    speeds = np.array([v.target_speed for v in svs])  # desired speeds
    assert speeds.min() >= 30 * KMH and speeds.max() <= 60 * KMH
    assert u.config["simulation_frequency"] == 20
    assert env.action_space.n == 3  # longitudinal meta-actions only
    assert len(u.road.pedestrians) == 2


def test_intersection_traffic_covers_every_route():
    seen = set()
    env = gym.make("bida/t-intersection-v0", config={"vehicles_count": 10})
    for seed in range(5):
        env.reset(seed=seed)
        seen |= {(v.route[0][:2], v.destination_lane[:2]) for v in surrounding(env.unwrapped)}
    assert {(("W", "Wj"), ("Ej", "E")), (("E", "Ej"), ("Wj", "W"))} <= seen  # straight both ways
    assert (("W", "Wj"), ("Sj", "S")) in seen and (("E", "Ej"), ("Sj", "S")) in seen  # into side
    assert (("S", "Sj"), ("Ej", "E")) in seen  # out of the side road


def test_left_turn_crosses_the_opposite_lane(empty_intersection):
    env = empty_intersection
    ys, done, info = [], False, {}
    while not done:
        _, _, terminated, truncated, info = env.step(2)  # FASTER along the turn path
        ys.append(env.vehicle.position[1])
        done = terminated or truncated
    assert info["success"] and not info["crashed"]
    assert info["task_time"] > 0
    eastbound = env.road.network.get_lane(("Wj", "Ej", 0))
    turn = env.road.network.get_lane(("Sj", "Wj", 0))
    on_eastbound = [
        eastbound.on_lane(turn.position(s, 0.0)) for s in np.linspace(0, turn.length, 50)
    ]
    assert any(on_eastbound)  # the turn path runs through the eastbound lane ...
    assert env.vehicle.lane_index == ("Wj", "W", 0)  # ... and ends in the westbound lane
    assert min(ys) < 0 < max(ys)


def test_pedestrians_are_seen_and_can_be_hit(empty_intersection):
    env = empty_intersection
    lane = env.road.network.get_lane(("S", "Sj", 0))
    ego_s = lane.local_coordinates(env.vehicle.position)[0]
    crosswalk = env.crosswalks[0]
    walker = standing_pedestrian(env, crosswalk, along=crosswalk.length / 2)
    walker.position = lane.position(ego_s + 8.0, 0.0)
    obs = env.observation_type.observe()
    assert obs[1, 0] == 1.0 and obs[1, 7] == 1.0  # nearest road user: a pedestrian
    assert obs[1, 1] == pytest.approx(8.0 / env.params.sensing_range, abs=1e-3)
    info = drive(env, lambda env: 2)
    assert info["crashed"] and walker.hit


def test_vehicles_stop_for_pedestrians(empty_intersection):
    env = empty_intersection
    crosswalk = next(cw for cw in env.crosswalks if cw.name == "west")
    walker = standing_pedestrian(env, crosswalk, along=crosswalk.road_from + 1.0)
    route = env.junction.routes["eastbound"]
    vehicle = put_on_lane(
        env,
        route[0],
        env.road.network.get_lane(route[0]).length - 60.0,
        12.0,
        cls=YieldingVehicle,
        route=list(route),
    )
    for _ in range(16):
        env.step(0)  # the ego brakes on the side road
    assert not vehicle.crashed and not walker.hit
    assert vehicle.speed < 0.5
    assert vehicle.position[0] < crosswalk.center[0] - crosswalk.width / 2


def test_highway_task_is_reachable(empty_highway):
    env = empty_highway
    info = drive(env, RuleDriver())
    assert info["success"] and not info["crashed"]
    assert env.vehicle.lane_index[2] == env.target_lane
    assert 0.5 < info["task_time"] < 10.0


def test_driving_off_the_road_is_a_collision(empty_highway):
    env = empty_highway
    place_ego(env, ("0", "1", 0), 300.0)
    env.vehicle.heading = -0.3  # towards the left edge
    env.vehicle.target_lane_index = ("0", "1", 0)
    env.vehicle.position[1] = -0.5
    _, _, terminated, _, info = env.step(1)
    assert terminated and info["crashed"]
    assert info["reward_safety"] <= -1.0


@pytest.mark.parametrize("env_id", ["bida/highway-v0", "bida/t-intersection-v0"])
def test_seeded_reset_is_reproducible(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    obs_a, _ = a.reset(seed=7)
    obs_b, _ = b.reset(seed=7)
    np.testing.assert_array_equal(obs_a, obs_b)
    for action in [1, 2, 1, 0, 1]:
        step_a, step_b = a.step(action), b.step(action)
        np.testing.assert_array_equal(step_a[0], step_b[0])
        assert step_a[1] == step_b[1]
    obs_c, _ = a.reset(seed=8)
    assert not np.array_equal(obs_a, obs_c)


def test_gym_make_takes_the_yaml_keys_and_rejects_others():
    env = gym.make("bida/highway-v0", config={"vehicles_count": 30, "lanes": 4})
    env.reset(seed=0)
    assert len(surrounding(env.unwrapped)) == 30
    assert len(lanes_of(env.unwrapped)) == 4
    with pytest.raises(ConfigError, match="vehicles_cuont"):
        gym.make("bida/highway-v0", config={"vehicles_cuont": 3})
    with pytest.raises(ConfigError, match="vehicles_count"):
        gym.make("bida/highway-v0", config={"vehicles_count": -3})


def test_scenarios_do_not_leak_through_idm_class_attributes():
    from highway_env.vehicle.behavior import IDMVehicle

    from bida.envs.scenarios.traffic import SurroundingVehicle

    before = SurroundingVehicle.DISTANCE_WANTED
    gym.make("intersection-v0").reset(seed=0)  # rewrites IDMVehicle's class attributes
    assert IDMVehicle.DISTANCE_WANTED == 7
    assert SurroundingVehicle.DISTANCE_WANTED == before == 10.0
