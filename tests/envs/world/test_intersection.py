"""The batched torch T-intersection against highway-env itself, from the same converted scenes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import bida.envs  # noqa: F401
from bida.envs.convert import scene_world, write_scene
from bida.envs.core.config import IntersectionConfig
from bida.envs.scenarios.traffic import YieldingVehicle
from bida.envs.world.intersection import FASTER, IntersectionWorld
from tests.helpers import (
    INVASIVE_INFO,
    bare_intersection,
    place_ego,
    put_on_lane,
    twin,
    walking_on_the_side_crosswalk,
)

# float64 and the same equations agree to round-off (observed < 1e-14 m); the steering
# controller divides by the speed, so at walking pace round-off can grow to ~1e-4 m over tens of
# seconds: the tolerances leave room for that, far below anything a metric could notice.
POSITION_TOL, SPEED_TOL = 1e-3, 1e-3


def road_users(env, world):
    """(reference, ours): rows x, y, speed of every vehicle present, then every pedestrian."""
    u = env.unwrapped
    vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
    rows = [[*v.position, v.speed] for v in vehicles]
    rows += [[*w.position, w.speed] for w in u.road.pedestrians]
    s = world.state
    present = s["present"][0]
    ours = torch.cat(
        [
            torch.stack([s["x"][0], s["y"][0], s["speed"][0]], -1)[present],
            torch.stack([s["walk_x"][0], s["walk_y"][0], s["walk_v"][0]], -1),
        ]
    )
    return np.array(rows), ours.numpy()


def play(env, world, actions):
    """Step both with the same actions; yield (info, world outcome) while both run."""
    for action in actions:
        _, reward, terminated, truncated, info = env.step(action)
        out = world.step(torch.tensor([action]))
        assert bool(out["terminated"][0]) == terminated
        assert reward == pytest.approx(float(out["reward"][0]), abs=1e-6)
        yield info, out
        if terminated or truncated:
            return


def test_traffic_and_pedestrians_agree_with_highway_env_for_five_seconds():
    yielded = turned = 0
    for seed in range(4):
        env, world = twin("intersection", seed)
        rng = np.random.default_rng(seed)
        actions = rng.choice(3, size=10, p=[0.2, 0.3, 0.5]).tolist()  # 5 s
        for _, out in play(env, world, actions):
            if out["terminated"][0]:
                break  # highway-env stops mid-decision there; the world finishes it
            reference, ours = road_users(env, world)
            assert reference.shape == ours.shape
            assert np.abs(reference[:, :2] - ours[:, :2]).max() < POSITION_TOL
            assert np.abs(reference[:, 2] - ours[:, 2]).max() < SPEED_TOL
            yielded += int(world.state["yielding"].sum())
            turned += int((world.lanes.is_arc[world.state["lane"]] & world.state["present"]).sum())
    assert yielded > 0 and turned > 0  # priority yielding and curved lanes were exercised


@pytest.mark.parametrize("seed", range(6))
def test_collisions_invasive_actions_and_successes_agree(seed):
    env, world = twin("intersection", seed)
    rng = np.random.default_rng(seed)
    actions = rng.choice(3, size=60, p=[0.2, 0.3, 0.5]).tolist()
    *_, (info, out) = play(env, world, actions)
    for key in INVASIVE_INFO:
        assert int(out[key][0]) == int(info[key]), key
    assert bool(out["crashed"][0]) == info["crashed"]
    assert bool(out["success"][0]) == info["success"]


def test_a_world_scene_replays_in_highway_env():
    world = IntersectionWorld(IntersectionConfig(vehicles_count=8), batch=3, dtype=torch.float64)
    for action in [1, 2, 2]:
        world.step(torch.full((3,), action))
    env = gym.make("bida/t-intersection-v0", config={"vehicles_count": 8})
    env.reset(seed=0)
    write_scene(world, env, index=2)
    for action in [2, 1]:
        env.step(action)
        world.step(torch.full((3,), action))
    reference, _ = road_users(env, world)
    s = world.state
    present = s["present"][2]
    ours = torch.cat(
        [
            torch.stack([s["x"][2], s["y"][2]], -1)[present],
            torch.stack([s["walk_x"][2], s["walk_y"][2]], -1),
        ]
    ).numpy()
    assert np.abs(reference[:, :2] - ours).max() < POSITION_TOL


def test_scene_distribution_is_shared_with_highway_env():
    cfg = IntersectionConfig(vehicles_count=10)
    world = IntersectionWorld(cfg, batch=512, seed=0)
    s = world.state
    present = s["present"][:, 1:]
    assert present.float().mean() > 0.9
    desired = s["target_speed"][:, 1:][present] * 3.6
    assert desired.min() >= 30 and desired.max() <= 60
    ego_lane = world.lanes.index[world.junction.ego_route[0]]
    assert (s["lane"][:, 0] == ego_lane).all()
    first = s["route"][:, 1:, 0]
    along, _ = world.lanes.local_coordinates(first, s["x"][:, 1:], s["y"][:, 1:])
    to_mouth = world.lanes.length[first] - along
    assert to_mouth[present].min() >= cfg.spawn_range[0] - 1e-3
    # one draw from highway-env's scenario: its vehicles follow the same routes and ranges
    env = gym.make("bida/t-intersection-v0", config={"vehicles_count": 10})
    env.reset(seed=0)
    speeds = [v.target_speed * 3.6 for v in env.unwrapped.road.vehicles[1:]]
    assert min(speeds) >= 30 and max(speeds) <= 60


def test_a_contact_after_the_success_within_a_decision_is_no_collision():
    # the ego 1 m short of the exit point at 10 m/s, a vehicle standing 7 m past it: success
    # after 0.1 s, contact after 0.3 s, inside one decision; highway-env ends the episode at
    # the success, the world simulates the decision to its end and must report the same
    env = bare_intersection()
    exit_lane = env.junction.ego_route[-1]
    exit_at = env.params.exit_distance
    place_ego(env, exit_lane, exit_at - 1.0)
    env.vehicle.route, env.vehicle.speed = [exit_lane], 10.0
    env.vehicle.target_speed = 10.0
    route = list(env.junction.routes["westbound"])
    put_on_lane(env, exit_lane, exit_at + 7.0, 0.0, cls=YieldingVehicle, route=route)
    world = scene_world(env, torch.float64)
    _, _, terminated, _, info = env.step(1)
    out = world.step(torch.tensor([1]))
    assert terminated and info["success"] and not info["crashed"]
    assert bool(world.state["crashed"][0, 0])  # the world's ego did touch the vehicle ...
    assert bool(out["success"][0]) and not bool(out["crashed"][0])  # ... after its success
    assert int(out["collision_with"][0]) == 0


@pytest.mark.parametrize("stops", [True, False])
def test_with_crosswalk_stops_the_ego_waits_for_a_pedestrian_on_the_crosswalk_in_both_backends(
    stops,
):
    # the ego speeding up towards the side road's crosswalk, a pedestrian on it: with
    # ego_crosswalk_stops it stops before the stop line, as the world's vehicles do, and holds
    # no one back; without, it drives on into the pedestrian's way, who stops for it
    env = walking_on_the_side_crosswalk(stops)
    world = scene_world(env, torch.float64)
    ego, line = env.vehicle, env.road.crosswalk_stops[env.junction.ego_route[0]][0][1]
    side = env.junction.ego_route[0]
    for info, out in play(env, world, [FASTER] * 8):  # 4 s
        reference, ours = road_users(env, world)
        assert np.abs(reference[:, :2] - ours[:, :2]).max() < POSITION_TOL
        held = int(info["invasive_crosswalk"])
        assert int(out["invasive_crosswalk"][0]) == held
    along = env.road.network.get_lane(side).local_coordinates(ego.position)[0]
    assert (along + ego.LENGTH / 2 < line) == stops
    assert (held == 0) == stops
    assert not any(w.hit for w in env.road.pedestrians)


def test_the_priority_rule_over_close_pairs_decides_as_over_all_pairs(monkeypatch):
    """The CPU's pair-list rule against the dense one on the rule's own inputs from 64 busy T
    scenes over 20 s: the same yielders and the same vehicles yielded to, in scenes where
    vehicles yield and where the standing-in-the-path deviation overrides the lanes' priority."""
    from bida.envs.world import regulation

    calls = []
    real = regulation.priority_yields

    def record(rule):
        calls.append(rule)
        return real(rule)

    monkeypatch.setattr(regulation, "priority_yields", record)
    world = IntersectionWorld(IntersectionConfig(vehicles_count=12), batch=64, seed=3)
    world.reset()
    for _ in range(40):
        world.step(torch.full((64,), FASTER))
    assert len(calls) >= 40
    yielders = overridden = 0
    for rule in calls:
        by_pairs, dense = regulation.yields_by_pairs(rule), regulation.yields_dense(rule)
        assert torch.equal(by_pairs[0], dense[0]) and torch.equal(by_pairs[1], dense[1])
        yielders += int(dense[0].sum())
        plain = regulation.yields_dense(rule._replace(lane=torch.zeros_like(rule.lane)))
        overridden += int((plain[0] != dense[0]).sum())  # one lane for all: no deviation
    assert yielders > 100 and overridden > 0


def test_route_poses_from_samples_are_the_lanes_poses():
    """The sampled route poses against the lanes' formulas along every SV route and the ego's,
    on the turns' arcs, across the lanes' joins, before the start and past the end (as far as
    the samples reach)."""
    from bida.envs.world.lanes import RoutePoses, route_pose, route_starts
    from bida.envs.world.models import wrap_to_pi

    world = IntersectionWorld(IntersectionConfig(), batch=1, seed=0)
    routes = torch.cat([world.routes, world.ego_route[None]])
    assert bool(world.lanes.is_arc[routes].bool().any())
    poses = RoutePoses(world.lanes, routes, before=20.0, after=150.0)
    starts = route_starts(world.lanes, routes)
    end = float(torch.where(starts.isfinite(), starts + world.lanes.length[routes], 0).max())
    s = torch.linspace(-20.0, end + 150.0, 20001, dtype=world.dtype).expand(len(routes), -1)
    exact = route_pose(world.lanes, routes[:, None], starts[:, None], s)
    sampled = poses.pose(torch.arange(len(routes))[:, None], s)
    assert float((exact[0] - sampled[0]).hypot(exact[1] - sampled[1]).max()) < 1e-3
    assert float(wrap_to_pi(exact[2] - sampled[2]).abs().max()) < 5e-3
