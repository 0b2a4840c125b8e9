"""The two scenarios as gymnasium envs: the env checker, a bounded observation space, pedestrians
in rendered frames, and ``env.config`` changes applied at reset as highway-env documents."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import bida.envs  # noqa: F401  (registers the gymnasium ids)
from bida.envs.core.config import IntersectionConfig
from bida.envs.core.observation import observation_bounds
from bida.envs.core.vehicle import MODEL
from bida.envs.scenarios.roads import TJunction
from bida.envs.world.env import WorldEnv
from bida.errors import ConfigError
from tests.helpers import put_on_lane, standing_pedestrian

IDS = ["bida/highway-v0", "bida/t-intersection-v0"]


def gym_warnings(caught: list) -> list[str]:
    """gymnasium's own warnings (its logger's) among `caught`, but the one that says the env
    checked has wrappers."""
    messages = [str(w.message) for w in caught]
    return [m for m in messages if "WARN:" in m and "different from the unwrapped" not in m]


@pytest.mark.parametrize("unwrapped", [True, False], ids=["unwrapped", "made"])
@pytest.mark.parametrize("env_id", IDS)
def test_env_checker_passes_without_warnings(env_id, unwrapped):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped if unwrapped else env)
    assert gym_warnings(caught) == []


def test_task_time_is_zero_until_success(empty_highway):
    env = empty_highway
    _, info = env.reset(seed=0)
    assert info["task_time"] == 0.0 and not info["success"]
    _, _, _, _, info = env.step(1)
    assert info["task_time"] == 0.0 and not info["success"]


@pytest.mark.parametrize("env_id", IDS)
def test_observations_lie_in_a_bounded_space(env_id):
    env = gym.make(env_id)
    space = env.observation_space
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert (space.low < space.high).all()
    env.action_space.seed(0)
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        assert space.contains(obs)
        for _ in range(6):
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            assert space.contains(obs), obs[~((space.low <= obs) & (obs <= space.high))]
            if terminated or truncated:
                break


def test_a_road_user_faster_than_highway_env_allows_is_clipped_into_the_space(empty_highway):
    env = empty_highway
    ego_lane = env.vehicle.lane_index
    s = env.vehicle.lane.local_coordinates(env.vehicle.position)[0]
    oncoming = put_on_lane(env, ego_lane, s + 30.0, 3 * MODEL.max_speed)
    oncoming.heading = np.pi  # closing at 3 * MAX_SPEED + the ego's speed
    obs = env.observation_type.observe()
    assert env.observation_space.contains(obs)
    assert obs[1, 3] == env.observation_space.low[1, 3]  # relative vx at its bound


@pytest.mark.parametrize("env_id", IDS)
def test_the_batched_world_declares_the_same_bounds(env_id):
    env = gym.make(env_id)
    world = WorldEnv(env.unwrapped.params, batch=2)
    spec = world.observation_spec["observation"]
    for bound, declared in (
        (spec.space.low, env.observation_space.low),
        (spec.space.high, env.observation_space.high),
    ):
        np.testing.assert_array_equal(bound[0].numpy(), declared)
        np.testing.assert_array_equal(bound[1].numpy(), declared)
    assert spec.is_in(world.reset()["observation"])


def test_the_t_task_bound_is_the_ego_route_length():
    p = IntersectionConfig()
    junction = TJunction(p.lane_width, p.lane_width + p.corner_radius, p.arm_length, p.side_length)
    side, turn, _ = junction.ego_route
    length = junction.lane_length(side) + junction.lane_length(turn) + p.exit_distance
    assert p.ego_route_length == pytest.approx(length)
    low, high = observation_bounds(p)
    assert torch.equal(
        high[0, 1:3], torch.full((2,), length / p.sensing_range, dtype=torch.float64)
    )
    assert torch.equal(low[0, 1:3], -high[0, 1:3])


def test_rendered_frames_show_pedestrians():
    env = gym.make(
        "bida/t-intersection-v0",
        render_mode="rgb_array",
        config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0},
    )
    env.reset(seed=0)
    u = env.unwrapped
    without = env.render().copy()
    offset = np.array([6.0, -8.0])  # east of and ahead of the ego, in view [m]
    walker = standing_pedestrian(u, u.crosswalks[0], along=1.0)
    walker.position = u.vehicle.position + offset
    with_walker = env.render()
    # the ego sits at the window's centering position; a metre is `scaling` pixels
    c, scaling = u.config["centering_position"], u.config["scaling"]
    height, width = with_walker.shape[:2]
    column, row = np.array([c[0] * width, c[1] * height]) + offset * scaling
    rows, columns = np.nonzero((with_walker != without).any(-1))
    assert len(rows) >= 9  # a disc, not a stray pixel
    assert np.abs(columns - column).max() <= 4 and np.abs(rows - row).max() <= 4
    assert env.render().tolist() == with_walker.tolist()  # the same scene, the same frame


def test_config_changes_take_effect_at_reset():
    env = gym.make("bida/highway-v0")
    u = env.unwrapped
    env.reset(seed=0)
    assert len(u.road.vehicles) == 1 + 20
    u.config["vehicles_count"] = 3
    u.config["observed_objects"] = 4
    obs, _ = env.reset(seed=0)
    assert len(u.road.vehicles) == 1 + 3 and u.params.vehicles_count == 3
    assert obs.shape == env.observation_space.shape == (5, 8)
    env.reset(seed=0, options={"config": {"vehicles_count": 2}})
    assert len(u.road.vehicles) == 1 + 2 and u.config["vehicles_count"] == 2


def test_bad_or_unknown_config_keys_are_rejected_by_name():
    env = gym.make("bida/highway-v0")
    u = env.unwrapped
    u.config["vehicles_count"] = -3
    with pytest.raises(ConfigError) as error:
        env.reset()
    assert error.value.key == "vehicles_count"
    u.config["vehicles_count"] = 3
    u.config["vehicles_cuont"] = 3
    with pytest.raises(ConfigError) as error:
        env.reset()
    assert error.value.key == "vehicles_cuont"
    with pytest.raises(ConfigError) as error:  # highway-env's, but the scenario's is its own
        gym.make("bida/highway-v0", config={"observation": {"type": "Kinematics"}})
    assert error.value.key == "observation" and "not used" in error.value.message
    with pytest.raises(ConfigError) as error:
        gym.make("bida/t-intersection-v0", config={"reward": {"w_succes": 1.0}})
    assert "w_succes" in error.value.key
