"""Shared helpers: real scenarios, built small."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from bida.envs.scenarios.highway import HighwayScenario
from bida.envs.scenarios.intersection import IntersectionScenario
from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.scenarios.traffic import SurroundingVehicle, YieldingVehicle


@pytest.fixture
def empty_highway() -> HighwayScenario:
    """The highway with no traffic, ego on lane 2 at 90 km/h (a target speed), target lane 3."""
    env = HighwayScenario(config={"vehicles_count": 0, "ego_speed_kmh": 90.0})
    env.reset(seed=0)
    return env


@pytest.fixture
def empty_intersection() -> IntersectionScenario:
    env = IntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0})
    env.reset(seed=0)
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
