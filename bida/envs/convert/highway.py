"""A highway scene between highway-env (:class:`~bida.envs.scenarios.highway.HighwayScenario`)
and a batched world (:class:`~bida.envs.world.highway.HighwayWorld`)."""

from __future__ import annotations

import torch

from bida.envs.convert.episode import load_episode, write_episode
from bida.envs.world.highway import HighwayWorld


def load_scene(world: HighwayWorld, env, index: int = 0) -> None:
    """Copy a highway-env highway scene (``env.unwrapped``) into scene `index` of `world`."""
    u = env.unwrapped
    vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
    if len(vehicles) != world.n:
        raise ValueError(f"the scene has {len(vehicles)} vehicles, the world {world.n}")
    fresh = world.empty_state(1)[0]
    columns = {
        "x": [v.position[0] for v in vehicles],
        "y": [v.position[1] for v in vehicles],
        "heading": [v.heading for v in vehicles],
        "speed": [v.speed for v in vehicles],
        "lane": [v.lane_index[2] for v in vehicles],
        "target_lane": [v.target_lane_index[2] for v in vehicles],
        "target_speed": [v.target_speed for v in vehicles],
        "delta": [getattr(v, "DELTA", 0.0) if v is not u.vehicle else 0.0 for v in vehicles],
        "timer": [getattr(v, "timer", 0.0) for v in vehicles],
        "crashed": [v.crashed for v in vehicles],
        "lane_changes": [
            getattr(v, "enable_lane_change", False) and v is not u.vehicle for v in vehicles
        ],
        "steering": [v.action["steering"] for v in vehicles],
        "accel": [v.action["acceleration"] for v in vehicles],
    }
    for key, values in columns.items():
        fresh[key] = torch.tensor(values, dtype=fresh[key].dtype, device=world.device)
    load_episode(fresh, env, vehicles)
    fresh["task_lane"] = int(u.target_lane)
    world.state[index] = fresh
    world.positions_changed()


def write_scene(world: HighwayWorld, env, index: int = 0) -> None:
    """Put scene `index` of `world` into a highway-env highway scenario with as many vehicles."""
    u = env.unwrapped
    vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
    if len(vehicles) != world.n:
        raise ValueError(f"the scene has {len(vehicles)} vehicles, the world {world.n}")
    s = world.state[index]
    net = u.road.network
    for i, v in enumerate(vehicles):
        v.position = torch.stack([s["x"][i], s["y"][i]]).double().cpu().numpy()
        v.heading, v.speed = float(s["heading"][i]), float(s["speed"][i])
        v.target_lane_index = ("0", "1", int(s["target_lane"][i]))
        v.target_speed = float(s["target_speed"][i])
        v.crashed = bool(s["crashed"][i])
        v.lane_index = net.get_closest_lane_index(v.position, v.heading)
        v.lane = net.get_lane(v.lane_index)
        if v is not u.vehicle:
            v.DELTA, v.timer = float(s["delta"][i]), float(s["timer"][i])
            v.enable_lane_change = bool(s["lane_changes"][i])
    write_episode(s, env)
    u.target_lane = int(s["task_lane"])
