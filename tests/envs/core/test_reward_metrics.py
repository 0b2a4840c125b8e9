"""Reward eq. 3-8 and the metrics, on hand-built states in the real scenarios."""

from __future__ import annotations

import math

import pytest
import torch

from bida.envs.core.metrics import box_clearance, count_onsets
from bida.envs.core.reward import RewardConfig, reward_terms, total_reward
from tests.helpers import put_on_lane

KMH = 1 / 3.6


def terms_for(**overrides):
    base = dict(
        collided=torch.tensor(False),
        completed=torch.tensor(False),
        no_feasible_plan=torch.tensor(False),
        min_distance=torch.tensor(3.0),
        offroad=torch.tensor(False),
        speed=torch.tensor(20.0),
        target_speed=25.0,
        delta_accel=torch.tensor(-2.0),
        delta_steering=torch.tensor(0.5),
        interaction_accel=torch.tensor(-3.0),
    )
    base.update(overrides)
    return reward_terms(RewardConfig(), **base)


def test_reward_terms_follow_equations_4_to_8():
    t = terms_for()
    assert float(t["success"]) == 0.0
    assert float(t["safety"]) == pytest.approx(-1 / (1 + 0.2 * 9.0))  # eq. 5
    assert float(t["efficiency"]) == pytest.approx(0.8)  # eq. 6
    assert float(t["comfort"]) == pytest.approx(-0.5 * 2.0 - 0.2 * 0.5)  # eq. 7
    assert float(t["interaction"]) == pytest.approx(-3.0)  # eq. 8
    assert float(terms_for(collided=torch.tensor(True))["success"]) == -10.0  # eq. 4
    assert float(terms_for(completed=torch.tensor(True))["success"]) == 10.0
    assert float(terms_for(no_feasible_plan=torch.tensor(True))["success"]) == -5.0
    assert float(terms_for(offroad=torch.tensor(True))["safety"]) == pytest.approx(-1 / 2.8 - 1.0)
    assert float(terms_for(speed=torch.tensor(40.0))["efficiency"]) == 1.0  # clipped
    w = RewardConfig(success=2.0, safety=0.5, comfort=0.1, efficiency=0.3, interaction=0.2)
    total = total_reward(w, t)
    expected = 0.5 * (-1 / 2.8) + 0.1 * (-1.1) + 0.3 * 0.8 + 0.2 * (-3.0)
    assert float(total) == pytest.approx(expected)


def test_reward_is_batched():
    n = 4
    t = reward_terms(
        RewardConfig(),
        collided=torch.tensor([True, False, False, False]),
        completed=torch.tensor([False, True, False, False]),
        no_feasible_plan=torch.tensor([False, False, True, False]),
        min_distance=torch.arange(n, dtype=torch.float32),
        offroad=torch.zeros(n, dtype=torch.bool),
        speed=torch.full((n,), 10.0),
        target_speed=20.0,
        delta_accel=torch.zeros(n),
        delta_steering=torch.zeros(n),
        interaction_accel=torch.zeros(n),
    )
    assert t["success"].tolist() == [-10.0, 10.0, -5.0, 0.0]
    assert t["safety"].shape == (n,)


def test_scenario_reward_on_a_hand_built_scene(empty_highway):
    env = empty_highway
    ego_lane = env.vehicle.lane_index
    ego_s = env.vehicle.lane.local_coordinates(env.vehicle.position)[0]
    speed = 90 * KMH
    put_on_lane(env, ego_lane, ego_s + 20.0, speed)  # a leader 20 m ahead at the same speed
    env.vehicle.target_lane_index = ego_lane
    _, reward, _, _, info = env.step(env.action_type.actions_indexes["IDLE"])
    gap = 20.0 - 5.0  # box clearance between two 5 m vehicles, centres 20 m apart
    assert info["min_distance"] == pytest.approx(gap, abs=1e-3)
    assert info["reward_safety"] == pytest.approx(-1 / (1 + 0.2 * gap**2), rel=1e-4)
    assert info["reward_efficiency"] == pytest.approx(90 / 120, rel=1e-4)
    assert info["reward_comfort"] == pytest.approx(0.0, abs=1e-6)
    assert info["reward_interaction"] == 0.0
    w = env.params.reward
    expected = w.safety * info["reward_safety"] + w.efficiency * info["reward_efficiency"]
    assert reward == pytest.approx(expected, rel=1e-4)


def test_box_clearance():
    ego = torch.tensor([0.0, 0.0, 0.0])
    size = torch.tensor([5.0, 2.0])
    others = torch.tensor(
        [[10.0, 0.0, 0.0], [0.0, 3.5, 0.0], [3.0, 0.5, 0.0], [0.0, 4.0, math.pi / 2]]
    )
    sizes = size.expand(4, 2)
    gaps = box_clearance(ego, size, others, sizes)
    assert gaps.tolist() == pytest.approx([5.0, 1.5, 0.0, 0.5])


def test_count_onsets():
    prev = torch.tensor([False, True, False, True])
    now = torch.tensor([True, True, False, False])
    assert int(count_onsets(prev, now)) == 1


def test_a_hard_braking_is_one_onset_and_a_steady_ego_invades_nobody(empty_highway):
    env = empty_highway
    lane = env.vehicle.lane_index
    ego_s = env.vehicle.lane.local_coordinates(env.vehicle.position)[0]
    env.vehicle.target_lane_index = lane
    follower = put_on_lane(env, lane, ego_s - 14.0, 33.0)  # much faster, too close behind the ego
    other_lane = (lane[0], lane[1], lane[2] - 1)
    put_on_lane(env, other_lane, ego_s + 60.0, 15.0)  # a slow leader in the next lane
    braker = put_on_lane(env, other_lane, ego_s + 45.0, 33.0)  # brakes for `slow`, not the ego
    hard_steps = 0
    for _ in range(3):
        _, _, _, _, info = env.step(env.action_type.actions_indexes["IDLE"])
        hard_steps += follower.action["acceleration"] < -2.0
    assert hard_steps >= 2  # the follower braked hard over several decisions ...
    assert info["hard_braking_onsets"] == 1  # ... one onset of the diagnostic count, and no
    assert info["invasive_actions"] == 0  # invasive action: it closed on a steady ego
    assert braker.action["acceleration"] < -2.0 or braker.speed < 30.0
    assert info["reward_interaction"] <= 0.0
