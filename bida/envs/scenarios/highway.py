"""The 5-lane highway of the paper (Table I): reach a target lane and settle in it."""

from __future__ import annotations

import numpy as np
import torch
from highway_env.road.road import Road

from bida.envs.core import collision
from bida.envs.core.config import HighwayConfig
from bida.envs.core.spawn import sample_highway_scene
from bida.envs.scenarios.base import Scenario
from bida.envs.scenarios.roads import highway_edges, highway_network
from bida.envs.scenarios.traffic import SurroundingVehicle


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
        net = highway_network(p.lanes, p.lane_width, p.road_length, p.speed_limit)
        self.road = Road(
            network=net, np_random=self.np_random, record_history=self.config["show_trajectories"]
        )
        generator = torch.Generator().manual_seed(int(self.np_random.integers(2**62)))
        scene = sample_highway_scene(p, 1, generator)[0]
        self.target_lane = int(scene["target_lane"])
        lane = net.get_lane(("0", "1", int(scene["ego_lane"])))
        ego = self.action_type.vehicle_class(
            self.road, lane.position(p.ego_start, 0.0), 0.0, float(scene["ego_speed"])
        )
        self.road.vehicles.append(ego)
        self.controlled_vehicles = [ego]
        for lane_id, x, speed, delta in zip(
            scene["lane"].tolist(),
            scene["x"].tolist(),
            scene["speed"].tolist(),
            scene["delta"].tolist(),
            strict=True,
        ):
            position = net.get_lane(("0", "1", lane_id)).position(x, 0.0)
            vehicle = SurroundingVehicle(self.road, position, 0.0, speed)
            vehicle.enable_lane_change = p.sv_model == "idm_mobil"
            vehicle.DELTA = delta
            self.road.vehicles.append(vehicle)

    def _simulate(self, action=None) -> None:
        name = None if action is None else self.action_type.actions.get(int(action))
        if self.params.ego_safe_lane_changes and name in ("LANE_LEFT", "LANE_RIGHT"):
            _from, _to, lane = self.vehicle.target_lane_index
            lane = int(
                np.clip(lane + (1 if name == "LANE_RIGHT" else -1), 0, self.params.lanes - 1)
            )
            if not self._ego_change_is_safe((_from, _to, lane)):
                action = self.action_type.actions_indexes["IDLE"]
        super()._simulate(action)

    def _ego_change_is_safe(self, lane_index) -> bool:
        """MOBIL's safety criterion for the ego heading for `lane_index`: its new follower
        there, with its own IDM, brakes no harder than b_safe behind it (highway-env's
        ``IDMVehicle.mobil``, as the SVs test their own changes)."""
        ego = self.vehicle
        _, rear = self.road.neighbour_vehicles(ego, lane_index)
        if rear is None:
            return True
        braking = rear.acceleration(ego_vehicle=rear, front_vehicle=ego)
        return bool(braking >= -rear.LANE_CHANGE_MAX_BRAKING_IMPOSED)

    def _manoeuvre_key(self) -> int:
        return int(self.vehicle.target_lane_index[2])

    def _ego_phase(self) -> int:
        ego = self.vehicle
        return int(collision.lane_phase(torch.tensor(ego.lane_index != ego.target_lane_index)))

    def reference_lanes(self) -> tuple[list, bool]:
        """The target lane's centreline, with lateral offsets."""
        return [self.vehicle.target_lane_index], True

    def road_edges(self, lane_index) -> tuple[float, float]:
        """The edges of the straight carriageway (as :meth:`offroad` tests them) from the centre
        of `lane_index`."""
        p = self.params
        return highway_edges(p.lanes, p.lane_width, lane_index[2])

    def view_window(self, ahead: float = 210.0) -> tuple[float, float, float, float]:
        """From 60 m behind the ego to `ahead` in front of it."""
        x0, p = float(self.vehicle.position[0]), self.params
        return x0 - 60, x0 + ahead, -10.0, 10 + p.lanes * p.lane_width

    def caption(self) -> str:
        p = self.params
        return f"highway, {p.vehicles_count} SVs: ego (green) to lane {self.target_lane}"

    def autopilot(self) -> SurroundingVehicle:
        """IDM + MOBIL towards the target lane."""
        old = self.vehicle
        ego = SurroundingVehicle(
            self.road,
            old.position,
            old.heading,
            old.speed,
            route=[(old.lane_index[0], old.lane_index[1], self.target_lane)],
        )
        ego.enable_lane_change = True
        return ego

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
