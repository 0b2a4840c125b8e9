"""Helpers the tests share: real scenarios, built small, and their twins on the batched world."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import bida.envs  # noqa: F401  (registers the gymnasium ids)
from bida.envs.convert import scene_world
from bida.envs.core import invasive
from bida.envs.core.config import HighwayConfig
from bida.envs.scenarios.highway import HighwayScenario
from bida.envs.scenarios.intersection import IntersectionScenario
from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.scenarios.traffic import SurroundingVehicle, YieldingVehicle
from bida.envs.world.highway import HighwayWorld

TWIN_CONFIGS = {
    "highway": ("bida/highway-v0", {"vehicles_count": 30, "spawn_headway": 0.3}),
    "intersection": ("bida/t-intersection-v0", {"vehicles_count": 10}),
}
"""Dense scenes of each scenario for the twin-agreement tests."""
INVASIVE_INFO = ("invasive_actions", *invasive.KEYS, "hard_braking_onsets")
"""The info keys of the invasive-action counts, the diagnostic one included."""


def cut_in_scene(faster: float = 0.0, **config) -> HighwayWorld:
    """A one-scene world: the ego on lane 1 at x = 0, one vehicle on lane 2 12 m behind it, at
    the ego's target speed plus `faster` [m/s] (`config`: more scenario keys)."""
    world = HighwayWorld(HighwayConfig(vehicles_count=1, **config), batch=1, seed=0)
    world.reset()
    w, v = world.p.lane_width, float(world.state["target_speed"][0, 0])
    x, y, speed = [0.0, -12.0], [w, 2 * w], [v, v + faster]
    return highway_pair(world, x, y, [0.0, 0.0], speed, lanes=[1, 2])


def highway_pair(world: HighwayWorld, x, y, heading, speed, lanes) -> HighwayWorld:
    """`world`'s one scene holding the ego and one vehicle: each argument lists (ego, other),
    the speeds also their target speeds, `lanes` their lanes and target lanes."""
    s = world.state
    for key, values in (
        ("x", x),
        ("y", y),
        ("heading", heading),
        ("speed", speed),
        ("target_speed", speed),
    ):
        s[key][0] = torch.tensor(values, dtype=s[key].dtype)
    s["lane"][0] = s["target_lane"][0] = torch.tensor(lanes)
    world.positions_changed()
    return world


def twin(scenario: str, seed: int, **config):
    """A seeded highway-env scenario and a float64 one-scene world holding the same scene."""
    env_id, defaults = TWIN_CONFIGS[scenario]
    env = gym.make(env_id, config={**defaults, **config})
    env.reset(seed=seed)
    return env, scene_world(env, torch.float64)


def bare_highway(**config) -> HighwayScenario:
    """The highway with only the ego (lane 2, 90 km/h) on the road, room for one more in its
    world twin (`config`: more scenario keys)."""
    env = HighwayScenario(config={"vehicles_count": 1, "ego_speed_kmh": 90.0, **config})
    env.reset(seed=0)
    env.road.vehicles = [env.vehicle]
    return env


def bare_intersection(pedestrians: int = 0, **config) -> IntersectionScenario:
    """The T with only the ego on the road (room for 3 vehicles in its world twin) and
    `pedestrians` per crosswalk (`config`: more scenario keys)."""
    env = IntersectionScenario(
        config={"vehicles_count": 3, "pedestrians_per_crosswalk": pedestrians, **config}
    )
    env.reset(seed=0)
    env.road.vehicles = [env.vehicle]
    return env


def put_on_lane(env, lane_index, s: float, speed: float, cls=SurroundingVehicle, **kwargs):
    """Add a surrounding vehicle at longitudinal position `s` of a lane, cruising at `speed`."""
    lane = env.road.network.get_lane(lane_index)
    vehicle = cls(env.road, lane.position(s, 0.0), lane.heading_at(s), speed, **kwargs)
    vehicle.target_speed = speed
    vehicle.enable_lane_change = False
    if cls is YieldingVehicle:
        vehicle.destination_lane = kwargs["route"][-1]
    env.road.vehicles.append(vehicle)
    return vehicle


def place_ego(env, lane_index, s: float) -> None:
    lane = env.road.network.get_lane(lane_index)
    ego = env.vehicle
    ego.position = np.array(lane.position(s, 0.0))
    ego.heading = lane.heading_at(s)
    ego.lane_index, ego.lane = lane_index, lane
    ego.target_lane_index = lane_index


def drive(env, choose) -> dict:
    """Step `env` with the action `choose(env)` until its episode ends; the last step's info."""
    while True:
        _, _, terminated, truncated, info = env.step(choose(env))
        if terminated or truncated:
            return info


def walking_on_the_side_crosswalk(stops: bool) -> IntersectionScenario:
    """The T with only the ego (25 m before the junction mouth, 20 km/h) and a slow pedestrian
    (0.5 m/s) just onto the side road's crosswalk ahead of it, the west crosswalk's pedestrian
    waiting on its kerb; ``ego_crosswalk_stops`` = `stops`."""
    env = bare_intersection(pedestrians=1, ego_crosswalk_stops=stops)
    for walker in env.road.pedestrians:
        walker.forward = True
        if walker.crosswalk.name == "side":
            walker.along, walker.wait, walker.speed = walker.crosswalk.road_from + 1.0, 0.0, 0.5
        else:
            walker.along, walker.wait = 0.0, 100.0
        walker.position = walker.crosswalk.point(walker.along)
    return env


def standing_pedestrian(env, crosswalk, along: float) -> Pedestrian:
    """A pedestrian who stands `along` metres into `crosswalk` (waiting 100 s), on the road."""
    walker = Pedestrian(env.road, crosswalk, along=along, speed=0.0, forward=True, waits=[100.0])
    walker.wait = 100.0
    env.road.pedestrians.append(walker)
    return walker


def run_cli(module: str, *args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    """``python -m <module> <args>`` in a subprocess, output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout
    )


RERUN = Path(sys.executable).with_name("rerun")
"""The Rerun CLI installed beside this Python."""
ENTITIES = [
    "/scene/lanes",
    "/scene/vehicles",
    "/scene/pedestrians",
    "/scene/plan",
    "/scene/mpc",
    "/tracking/lateral_error",
    "/controls/steering",
    "/reward/total",
    "/tree/nodes",
    "/tree/edges",
    "/tree/chosen",
]
"""Entities every recorded closed-loop search episode of the T holds (``/scene/pedestrians`` is
logged only in frames with pedestrians: never on the highway)."""


def rrd(*args: str) -> subprocess.CompletedProcess:
    """``rerun rrd <args>``, output captured as text."""
    return subprocess.run(
        [str(RERUN), "rrd", *args], capture_output=True, text=True, timeout=120, check=False
    )


def waiting_at_the_line():
    """The ego standing 8 m before the T's mouth, a side-road vehicle 22 m behind it at 9 m/s."""
    env = bare_intersection()
    approach = env.junction.ego_route[0]
    length = env.road.network.get_lane(approach).length
    place_ego(env, approach, length - 8.0)
    env.vehicle.speed = 0.0
    route = list(env.junction.routes["side_right_out"])
    put_on_lane(env, approach, length - 30.0, 9.0, cls=YieldingVehicle, route=route)
    return env
