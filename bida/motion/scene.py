"""What the lower level reads of the scene whose ego it drives, on either backend.

:class:`~bida.motion.closed_loop.LowerLevel` plans and tracks through a :class:`Scene`: a
highway-env scenario (:class:`HighwayEnvScene`, the ego an ``EgoVehicle``) or one scene of a
batched world (:class:`WorldScene`, the ego column 0 of scene ``index``). Both give the same
numbers for the same scene: the worlds hold highway-env's road network and follow its rules
(tests/test_evaluate.py).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
import torch
from highway_env.road.lane import AbstractLane

from bida.envs.convert import load_scene, scene_world
from bida.envs.scenarios.base import Scenario
from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.world.base import World
from bida.envs.world.forecast import Forecast, Observation, make_reaction, observe
from bida.envs.world.models import MODEL

LaneIndex = tuple[str, str, int]


class Ego(NamedTuple):
    """The ego as the lower level sees it."""

    x: float
    y: float
    heading: float
    speed: float
    target_speed: float
    lane: LaneIndex
    target_lane: LaneIndex
    length: float
    width: float


class Scene(Protocol):
    """One scene's ego and road, its other road users, and what the lower level tells it."""

    time: float
    """[s] the scene's clock"""
    simulation_period: float
    decision_period: float
    pedestrians: bool
    crosswalk_stops: dict
    """lane index -> [(crosswalk, stop line along the lane [m])] (``JunctionRoad``'s)"""

    def ego(self) -> Ego: ...

    def lane(self, index: LaneIndex) -> AbstractLane: ...

    def reference_lanes(self) -> tuple[list[LaneIndex], bool]:
        """The lanes the reference path joins, and whether lateral offsets are sampled."""
        ...

    def road_edges(self) -> tuple[float, float] | None:
        """The carriageway's edges from the target lane's centre [m], or None."""
        ...

    def road_users(self) -> np.ndarray:
        """Rows (x, y, heading, speed, length, width) of every road user but the ego."""
        ...

    def forecast(self) -> Forecast:
        """The reactive prediction of the scene as observed now."""
        ...

    def hold_steering(self) -> float:
        """highway-env's lane keeping on the ego's current lane (the MPC's fallback)."""
        ...

    def report_no_feasible_plan(self) -> None: ...


class HighwayEnvScene:
    """A highway-env scenario's scene (its world twin rebuilt for the reactive prediction)."""

    def __init__(self, env: Scenario) -> None:
        self.env = env
        self.simulation_period = 1.0 / env.params.simulation_frequency
        self.decision_period = 1.0 / env.params.policy_frequency
        self.crosswalk_stops = getattr(env.road, "crosswalk_stops", {})
        self.world: World | None = None
        self.reaction = None

    @property
    def time(self) -> float:
        return self.env.sim_time

    @property
    def pedestrians(self) -> bool:
        return bool(self.env.pedestrians)

    def ego(self) -> Ego:
        v = self.env.vehicle
        return Ego(
            float(v.position[0]),
            float(v.position[1]),
            float(v.heading),
            float(v.speed),
            float(v.target_speed),
            v.lane_index,
            v.target_lane_index,
            v.LENGTH,
            v.WIDTH,
        )

    def lane(self, index: LaneIndex) -> AbstractLane:
        return self.env.road.network.get_lane(index)

    def reference_lanes(self) -> tuple[list[LaneIndex], bool]:
        return self.env.reference_lanes()

    def road_edges(self) -> tuple[float, float] | None:
        return self.env.road_edges(self.env.vehicle.target_lane_index)

    def road_users(self) -> np.ndarray:
        users = self.env.road_users()
        rows = [[*u.position, u.heading, u.speed, u.LENGTH, u.WIDTH] for u in users]
        return np.array(rows, dtype=float).reshape(len(users), 6)

    def forecast(self) -> Forecast:
        if self.world is None or len(self.env.road.vehicles) > self.world.n:
            self.world = scene_world(self.env, torch.float64)  # room for the scene as it is
            self.reaction = make_reaction(self.world)
        load_scene(self.world, self.env)
        return Forecast(self.world, reaction=self.reaction)

    def hold_steering(self) -> float:
        ego = self.env.vehicle
        return float(ego.steering_control(ego.lane_index))

    def report_no_feasible_plan(self) -> None:
        self.env.report_no_feasible_plan()


class WorldEgos:
    """The egos of every scene of a world as read at the last :meth:`read` (one copy to the
    host per simulation step instead of one per scene and quantity)."""

    KEYS = ("x", "y", "heading", "speed", "target_speed", "lane", "target_lane")

    def __init__(self, world: World) -> None:
        self.world = world
        self.read()

    def read(self) -> None:
        """Take the egos' state and the scenes' clocks as they are now."""
        s = self.world.state
        self.columns = {key: s[key][:, 0].tolist() for key in self.KEYS}
        self.time = s["sim_time"].tolist()

    def ego(self, index: int) -> Ego:
        c, world = self.columns, self.world
        return Ego(
            *(c[key][index] for key in self.KEYS[:5]),
            world.lane_index(c["lane"][index]),
            world.lane_index(c["target_lane"][index]),
            MODEL.length,
            MODEL.width,
        )


class WorldForecasts:
    """Forecasts of the scenes of a world from one observation of all of them, taken at the
    last :meth:`read` (one observation of the batch per plan instead of one per scene)."""

    def __init__(self, world: World) -> None:
        self.world, self.reaction = world, make_reaction(world)
        self.observation: Observation | None = None

    def read(self) -> None:
        """Observe every scene as it is now."""
        self.observation = observe(self.world, self.reaction)

    def forecast(self, index: int) -> Forecast:
        return Forecast(self.world, index, self.reaction, self.observation)


class WorldScene:
    """Scene `index` of a batched world (its road and lane keeping are the world's); `egos`
    and `forecasts`: where its ego is read and its others observed, shared by the scenes of a
    batched lower level that reads them at every step and plan (afresh at every call when not
    given)."""

    def __init__(
        self,
        world: World,
        index: int,
        egos: WorldEgos | None = None,
        forecasts: WorldForecasts | None = None,
    ) -> None:
        self.world, self.index = world, index
        self.simulation_period = 1.0 / world.p.simulation_frequency
        self.decision_period = 1.0 / world.p.policy_frequency
        self.crosswalk_stops = world.crosswalk_stops
        self.pedestrians = world.walkers > 0
        self.egos, self.forecasts = egos, forecasts
        self.reaction = None

    def _egos(self) -> WorldEgos:
        return WorldEgos(self.world) if self.egos is None else self.egos

    @property
    def time(self) -> float:
        return self._egos().time[self.index]

    def ego(self) -> Ego:
        return self._egos().ego(self.index)

    def lane(self, index: LaneIndex) -> AbstractLane:
        return self.world.network.get_lane(index)

    def reference_lanes(self) -> tuple[list[LaneIndex], bool]:
        return self.world.reference_lanes(self.index)

    def road_edges(self) -> tuple[float, float] | None:
        return self.world.road_edges(self.index)

    def road_users(self) -> np.ndarray:
        s, b = self.world.state, self.index
        present = s["present"][b, 1:]
        pose = lambda prefix, speed, where: torch.stack(  # noqa: E731
            [s[prefix + key][b][where] for key in ("x", "y", "heading", speed)], -1
        )
        rows = [_sized(pose("", "speed", slice(1, None))[present], MODEL.length, MODEL.width)]
        if self.pedestrians:
            rows.append(
                _sized(pose("walk_", "v", slice(None)), Pedestrian.LENGTH, Pedestrian.WIDTH)
            )
        return torch.cat(rows).numpy()

    def forecast(self) -> Forecast:
        if self.forecasts is not None:
            return self.forecasts.forecast(self.index)
        if self.reaction is None:
            self.reaction = make_reaction(self.world)
        return Forecast(self.world, self.index, reaction=self.reaction)

    def hold_steering(self) -> float:
        return float(self.world.hold_steering()[self.index])

    def report_no_feasible_plan(self) -> None:
        scenes = torch.zeros(self.world.batch, dtype=torch.bool, device=self.world.device)
        scenes[self.index] = True
        self.world.report_no_feasible_plan(scenes)


def _sized(poses: torch.Tensor, length: float, width: float) -> torch.Tensor:
    """Rows (x, y, heading, speed) with the road users' `length` and `width` appended."""
    poses = poses.double()
    return torch.cat([poses, poses.new_tensor([length, width]).expand(len(poses), 2)], -1)
