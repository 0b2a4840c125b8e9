"""The batched torch highway against highway-env itself, from the same converted scenes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import bida.envs  # noqa: F401
from bida.envs.convert import load_scene, scene_world, write_scene
from bida.envs.core.config import HighwayConfig
from bida.envs.world.highway import HighwayWorld
from tests.helpers import INVASIVE_INFO, bare_highway, highway_pair, put_on_lane, twin

POSITION_TOL, SPEED_TOL = 1e-6, 1e-6  # float64, same equations: agreement to round-off


def states(env, world):
    u = env.unwrapped
    vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
    reference = np.array([[*v.position, v.speed, v.lane_index[2]] for v in vehicles])
    s = world.state
    ours = torch.stack([s["x"][0], s["y"][0], s["speed"][0], s["lane"][0].double()], -1).numpy()
    return reference, ours


def test_traffic_agrees_with_highway_env_for_five_seconds_with_lane_changes():
    actions = [1, 3, 0, 1, 1, 4, 2, 1, 3, 1]  # 5 s of ego meta-actions
    lane_changes = 0
    for seed in range(4):
        env, world = twin("highway", seed)
        start_lanes = states(env, world)[0][:, 3]
        for action in actions:
            _, reward, terminated, truncated, info = env.step(action)
            out = world.step(torch.tensor([action]))
            assert bool(out["terminated"][0]) == terminated
            if terminated or truncated:
                break
            reference, ours = states(env, world)
            assert np.abs(reference[:, :2] - ours[:, :2]).max() < POSITION_TOL
            assert np.abs(reference[:, 2] - ours[:, 2]).max() < SPEED_TOL
            assert reward == pytest.approx(float(out["reward"][0]), abs=1e-9)
        lane_changes += int((states(env, world)[0][1:, 3] != start_lanes[1:]).sum())
    assert lane_changes > 0  # MOBIL changed lanes while we compared


@pytest.mark.parametrize("seed", range(6))
def test_collisions_and_invasive_actions_agree(seed):
    env, world = twin("highway", seed, duration=15)
    rng = np.random.default_rng(seed)
    for _ in range(30):
        action = int(rng.integers(5))
        _, _, terminated, truncated, info = env.step(action)
        out = world.step(torch.tensor([action]))
        assert bool(out["crashed"][0]) == bool(info["crashed"])
        for key in INVASIVE_INFO:
            assert int(out[key][0]) == int(info[key]), key
        assert bool(out["success"][0]) == bool(info["success"])
        if terminated or truncated:
            break


def test_a_world_scene_replays_in_highway_env():
    world = HighwayWorld(HighwayConfig(vehicles_count=20), batch=3, dtype=torch.float64, seed=5)
    for _ in range(4):
        world.step(torch.ones(3, dtype=torch.long))
    env = gym.make("bida/highway-v0", config={"vehicles_count": 20})
    env.reset(seed=0)
    write_scene(world, env, index=2)
    replica = HighwayWorld(env.unwrapped.params, batch=1, dtype=torch.float64)
    load_scene(replica, env)
    for key in ("x", "y", "speed", "target_lane", "target_speed"):
        torch.testing.assert_close(replica.state[key][0], world.state[key][2])
    for key in ("timer", "delta"):  # IDM / MOBIL state of the surrounding vehicles
        torch.testing.assert_close(replica.state[key][0, 1:], world.state[key][2, 1:])
    for _ in range(6):
        env.step(1)
        world.step(torch.ones(3, dtype=torch.long))
        reference = np.array(
            [
                v.position
                for v in [env.unwrapped.vehicle]
                + [v for v in env.unwrapped.road.vehicles if v is not env.unwrapped.vehicle]
            ]
        )
        ours = torch.stack([world.state["x"][2], world.state["y"][2]], -1).numpy()
        assert np.abs(reference - ours).max() < POSITION_TOL


def test_scene_distribution_is_shared_with_highway_env():
    cfg = HighwayConfig(vehicles_count=30)
    world = HighwayWorld(cfg, batch=256, seed=0)
    gaps = []
    s = world.state
    for b in range(256):
        for lane in range(cfg.lanes):
            xs = torch.sort(s["x"][b][s["lane"][b] == lane]).values
            gaps.extend(torch.diff(xs).tolist())
    assert min(gaps) >= cfg.spawn_gap
    speeds = s["target_speed"][:, 1:] * 3.6
    assert speeds.min() >= 80 and speeds.max() <= 120
    distance = (s["task_lane"] - s["lane"][:, 0]).abs()
    assert distance.min() >= 1 and distance.max() <= 2


def test_constant_velocity_prediction_is_the_search_transition_model():
    from bida.envs.world.prediction import constant_velocity_positions, velocity

    world = HighwayWorld(HighwayConfig(vehicles_count=5), batch=2, dtype=torch.float64)
    s = world.state
    s["heading"][:, 1] = 0.1
    vx, vy = velocity(s["heading"], s["speed"])
    t = torch.tensor([0.5, 2.0], dtype=torch.float64)
    x, y = constant_velocity_positions(
        s["x"][..., None], s["y"][..., None], vx[..., None], vy[..., None], t
    )
    assert x.shape == (2, 6, 2)
    heading = torch.tensor(0.1, dtype=torch.float64)
    torch.testing.assert_close(
        x[:, 1, -1], s["x"][:, 1] + s["speed"][:, 1] * torch.cos(heading) * 2.0
    )
    torch.testing.assert_close(
        y[:, 1, 0], s["y"][:, 1] + s["speed"][:, 1] * torch.sin(heading) * 0.5
    )


def test_ego_safe_lane_changes_keep_the_lane_where_the_new_follower_would_brake_hard():
    """``ego_safe_lane_changes``: LANE_LEFT with a follower on the left lane `behind` metres back
    (at the ego's speed, wanting 5 m/s more) is carried out by both backends alike, only where
    MOBIL's safety criterion holds; without the option, always."""
    left, verdicts = 1, {}
    for behind in (15.0, 40.0, 60.0, 80.0, 150.0):
        for safe_only in (False, True):
            env = bare_highway(ego_safe_lane_changes=safe_only)
            ego = env.vehicle
            lane = ego.lane_index
            follower = put_on_lane(env, (*lane[:2], left), ego.position[0] - behind, ego.speed)
            follower.target_speed = ego.speed + 5.0
            world = scene_world(env, torch.float64)
            env.step(0)
            world.step(torch.tensor([0]))
            changed = env.vehicle.target_lane_index[2] == left
            assert int(world.state["target_lane"][0, 0]) == env.vehicle.target_lane_index[2]
            if safe_only:
                verdicts[behind] = changed
            else:
                assert changed
    assert not verdicts[15.0] and verdicts[150.0] and len(set(verdicts.values())) == 2


def test_neighbours_on_every_lane_are_highway_envs():
    """Front and rear of every vehicle on every lane, against highway-env's own
    ``Road.neighbour_vehicles``, over scenes with vehicles between lanes (lane changes under
    way: on two lanes by the margin) and at both ends of the traffic."""
    checked = between = 0
    for seed in range(3):
        env, world = twin("highway", seed)
        u = env.unwrapped
        for action in [3, 1, 4, 1, 1, 0, 1, 1]:
            _, _, terminated, truncated, _ = env.step(action)
            world.step(torch.tensor([action]))
            if terminated or truncated:  # highway-env's scene stops here
                break
            vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
            index = {id(v): i for i, v in enumerate(vehicles)}
            lane_of = world.state["lane"][0]
            for lane in range(world.p.lanes):
                front, rear = world._neighbours(torch.full_like(lane_of, lane)[None])
                for i, v in enumerate(vehicles):
                    ref = u.road.neighbour_vehicles(v, ("0", "1", lane))
                    expected = [-1 if r is None else index[id(r)] for r in ref]
                    assert [int(front[0, i]), int(rear[0, i])] == expected, (seed, lane, i)
                    checked += 1
            off_centre = (world.state["y"][0] / world.p.lane_width - lane_of).abs()
            between += int((off_centre > 0.2).sum())
    assert checked > 2000 and between > 0


def test_the_accelerator_path_of_the_lane_decisions_drives_as_the_cpu_path():
    """MOBIL and the lane-change abort test run on the deciding vehicles only on the CPU and
    on every entry, masked, on an accelerator: forced onto the latter here, the same
    trajectories bit for bit over 5 s of random ego actions, lane changes among them."""
    config = HighwayConfig(vehicles_count=20)
    worlds = [HighwayWorld(config, batch=32, seed=4) for _ in range(2)]
    worlds[1]._where = worlds[1]._every_entry
    generator = torch.Generator().manual_seed(0)
    changes = 0
    for _ in range(10):
        action = torch.randint(0, 5, (32,), generator=generator)
        before = worlds[0].state["target_lane"][:, 1:].clone()
        for world in worlds:
            world.step(action)
        changes += int((worlds[0].state["target_lane"][:, 1:] != before).sum())
        for key in ("x", "y", "speed", "heading", "target_lane"):
            assert torch.equal(worlds[0].state[key], worlds[1].state[key]), key
    assert changes > 10


@pytest.mark.parametrize(
    "y, heading, settles_on",
    [
        (5.22, 0.36, 7.0),  # mid-change to lane 2, highway-env's steep heading: not lane 4
        (5.22, -0.36, 3.5),  # back towards lane 1
        (3.5, -0.1, 0.0),  # leaving lane 1's centre for lane 0
        (3.5, 0.0, 3.5),  # keeping lane 1
    ],
)
def test_a_vehicle_changing_lanes_is_predicted_onto_the_next_lane_only(y, heading, settles_on):
    """The ego on lane 3 (y = 10.5) beside a vehicle changing lanes 8 m ahead of it: the
    prediction ends the lane change on the next lane centre in its direction; the lookahead
    alone carried a heading of 0.36 rad across lane 2 into the ego's lane."""
    from bida.envs.world.forecast import Forecast

    world = cut_in_scene_at(y, heading)
    t = torch.arange(21, dtype=world.dtype) * 0.25
    ego = [world.state[key][0, 0].expand(1, 21) for key in ("x", "y", "heading", "speed")]
    ego[0] = ego[0] + ego[3] * t
    motion = Forecast(world).roll(*ego, 0.25)
    lateral = motion.y[0, 0]
    assert float(lateral[-1]) == pytest.approx(settles_on, abs=0.1)
    assert float((lateral - settles_on).abs().max()) <= abs(y - settles_on) + 0.05  # no overshoot


def cut_in_scene_at(y: float, heading: float) -> HighwayWorld:
    """A one-scene highway: the ego on lane 3 at 28 m/s, one vehicle at 23.7 m/s 8 m ahead at
    lateral position `y` heading `heading`."""
    world = HighwayWorld(HighwayConfig(vehicles_count=1), batch=1, seed=0)
    world.reset()
    lanes = [3, round(y / world.p.lane_width)]
    return highway_pair(world, [0.0, 8.0], [10.5, y], [0.0, heading], [28.0, 23.7], lanes)
