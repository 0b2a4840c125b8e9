"""The 5-lane highway of the paper (Table I): reach a target lane and settle in it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from highway_env.road.road import Road

from bida.envs.roads import highway_network
from bida.envs.scenario import KMH, Scenario, ScenarioConfig, _pair
from bida.envs.traffic import SurroundingVehicle
from bida.errors import require


@dataclass
class HighwayConfig(ScenarioConfig):
    """Highway keys; Table I values by default (``conf/env/highway.yaml`` documents each)."""

    road_length: float = 2000.0
    ego_start: float = 300.0
    spawn_window: list[float] = field(default_factory=lambda: [-80.0, 200.0])
    target_lane_distance: list[int] = field(default_factory=lambda: [1, 2])
    settle_lateral: float = 0.3
    settle_heading: float = 0.05
    spawn_headway: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        behind, ahead = _pair(self.spawn_window, "spawn_window")
        require(behind < 0 < ahead, "spawn_window", "must be [negative, positive] metres")
        near, far = _pair(self.target_lane_distance, "target_lane_distance")
        require(
            1 <= near <= far <= self.lanes - 1,
            "target_lane_distance",
            f"must satisfy 1 <= near <= far <= lanes - 1 ({self.lanes - 1})",
        )
        require(self.ego_start + behind >= 0, "ego_start", "spawn window starts before the road")


class HighwayScenario(Scenario):
    """Ego on a random lane must change to a target lane 1-2 lanes away amid IDM/MOBIL traffic.

    Success when the ego is in the target lane within ``settle_lateral`` of its centre and
    ``settle_heading`` of its direction; ``task_time`` is the lane-changing time.
    Task features in the observation: the signed lateral distance to the target lane's centre
    and the ego's lateral position across the road, both divided by the road width.
    """

    params_class = HighwayConfig
    lateral_actions = True
    params: HighwayConfig

    def _build_scene(self) -> None:
        p = self.params
        rng = self.np_random
        net = highway_network(p.lanes, p.lane_width, p.road_length, p.speed_limit)
        self.road = Road(
            network=net, np_random=rng, record_history=self.config["show_trajectories"]
        )
        ego_lane = int(rng.integers(p.lanes))
        self.target_lane = self._draw_target_lane(ego_lane)
        lane = net.get_lane(("0", "1", ego_lane))
        ego = self.action_type.vehicle_class(
            self.road,
            lane.position(p.ego_start, 0.0),
            lane.heading_at(p.ego_start),
            p.ego_speed_kmh * KMH,
        )
        self.road.vehicles.append(ego)
        self.controlled_vehicles = [ego]
        occupied = {ego_lane: [(p.ego_start, ego.speed)]}
        low, high = p.sv_speed_kmh
        for _ in range(p.vehicles_count):
            speed = float(rng.uniform(low, high)) * KMH
            lane_id, s = self._free_spot(occupied, speed)
            lane = net.get_lane(("0", "1", lane_id))
            vehicle = SurroundingVehicle(
                self.road, lane.position(s, 0.0), lane.heading_at(s), speed
            )
            vehicle.enable_lane_change = p.sv_model == "idm_mobil"
            vehicle.randomize_behavior()
            self.road.vehicles.append(vehicle)

    def _draw_target_lane(self, ego_lane: int) -> int:
        near, far = self.params.target_lane_distance
        choices = [lane for lane in range(self.params.lanes) if near <= abs(lane - ego_lane) <= far]
        return int(self.np_random.choice(choices))

    def _free_spot(
        self, occupied: dict[int, list[tuple[float, float]]], speed: float
    ) -> tuple[int, float]:
        """A (lane, position) at least ``spawn_gap + spawn_headway * speed`` from its neighbours in
        the lane; the window grows ahead of the ego when the scene is too dense for it."""
        p = self.params
        behind, ahead = p.spawn_window
        while True:
            for _ in range(50):
                lane_id = int(self.np_random.integers(p.lanes))
                s = p.ego_start + float(self.np_random.uniform(behind, ahead))
                if all(
                    abs(s - other) >= p.spawn_gap + p.spawn_headway * max(speed, other_speed)
                    for other, other_speed in occupied.get(lane_id, [])
                ):
                    occupied.setdefault(lane_id, []).append((s, speed))
                    return lane_id, s
            ahead += 20.0

    @property
    def road_width(self) -> float:
        return self.params.lanes * self.params.lane_width

    def lateral_position(self) -> float:
        """The ego's y relative to the centre of lane 0 [m]."""
        return float(self.vehicle.position[1])

    def task_complete(self) -> bool:
        ego, p = self.vehicle, self.params
        if ego.lane_index[2] != self.target_lane:
            return False
        _, lateral = ego.lane.local_coordinates(ego.position)
        return abs(lateral) <= p.settle_lateral and abs(self.heading_to_path()) <= p.settle_heading

    def task_features(self) -> np.ndarray:
        p = self.params
        y = self.lateral_position()
        to_target = self.target_lane * p.lane_width - y
        centre = (p.lanes - 1) * p.lane_width / 2
        return np.array([to_target / self.road_width, (y - centre) / (self.road_width / 2)])

    def offroad(self) -> bool:
        """Contact with the road edge: a corner of the ego's box is outside the carriageway."""
        ego, p = self.vehicle, self.params
        corners_y = ego.polygon()[:, 1]
        return bool(
            corners_y.min() < -p.lane_width / 2 or corners_y.max() > (p.lanes - 0.5) * p.lane_width
        )
