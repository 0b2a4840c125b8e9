"""The unsignalized T-intersection of the paper (Table I): a left turn from the side road.

The ego leaves the side road, crosses the eastbound lane, and joins the westbound lane past a
crosswalk. Surrounding vehicles drive IDM on routes straight through both ways and into / out of
the side road; conflicts are resolved by lane priority (main road over side road), and every
vehicle stops for pedestrians on the crosswalks of its route. All surrounding vehicles start
on the approaches; one that reaches the end of its route leaves the scene.
"""

from __future__ import annotations

import numpy as np
import torch

from bida.envs.core import collision
from bida.envs.core.config import IntersectionConfig
from bida.envs.core.spawn import sample_intersection_scene
from bida.envs.core.units import KMH
from bida.envs.scenarios.base import Scenario
from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.scenarios.roads import JunctionRoad, TJunction
from bida.envs.scenarios.traffic import YieldingVehicle


class IntersectionScenario(Scenario):
    """Left turn at an unsignalized T with crossing pedestrians; longitudinal meta-actions only.

    Success when the ego is ``exit_distance`` metres into the westbound lane past the junction:
    ``task_time`` is the intersection-passing time. Task features in the observation: the
    remaining route length to the exit point and the signed distance to the junction mouth
    (negative once inside), both divided by the sensing range.
    """

    params_class = IntersectionConfig
    lateral_actions = False
    params: IntersectionConfig

    def _build_scene(self) -> None:
        p = self.params
        self.junction = TJunction(
            p.lane_width, p.lane_width + p.corner_radius, p.arm_length, p.side_length
        )
        self.road = JunctionRoad(
            network=self.junction.network(p.speed_limit),
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
        )
        self.crosswalks = self.junction.crosswalks(p.crosswalk_width, p.kerb_width)
        self.road.setup_crosswalks(self.crosswalks, p.pedestrian_approach_margin)
        self._make_ego()
        self._populate()

    def _make_ego(self) -> None:
        p = self.params
        lane = self.road.network.get_lane(self.junction.ego_route[0])
        s = lane.length - p.ego_start_distance
        ego = self.action_type.vehicle_class(
            self.road,
            lane.position(s, 0.0),
            lane.heading_at(s),
            p.ego_speed_kmh * KMH,
            route=list(self.junction.ego_route),
        )
        ego.crosswalk_stops = p.ego_crosswalk_stops
        self.road.vehicles.append(ego)
        self.controlled_vehicles = [ego]

    def _populate(self) -> None:
        """Surrounding vehicles and pedestrians from the scene sampler shared with the batched
        world (:func:`bida.envs.spawn.sample_intersection_scene`)."""
        p, junction = self.params, self.junction
        generator = torch.Generator().manual_seed(int(self.np_random.integers(2**62)))
        scene = sample_intersection_scene(p, junction, 1, generator)[0]
        for k in range(p.vehicles_count):
            if not bool(scene["present"][k]):
                continue
            route = list(junction.routes[junction.route_names[int(scene["route"][k])]])
            lane, s = self.road.network.get_lane(route[0]), float(scene["s"][k])
            vehicle = YieldingVehicle(
                self.road,
                lane.position(s, 0.0),
                lane.heading_at(s),
                float(scene["speed"][k]),
                route=route,
            )
            vehicle.target_speed = float(scene["desired"][k])
            vehicle.enable_lane_change = False
            vehicle.destination_lane = route[-1]
            vehicle.DELTA = float(scene["delta"][k])
            self.road.vehicles.append(vehicle)
        for cw, along, speed, forward, waits in zip(
            scene["walk_crosswalk"].tolist(),
            scene["walk_along"].tolist(),
            scene["walk_speed"].tolist(),
            scene["walk_forward"].tolist(),
            scene["walk_waits"].tolist(),
            strict=True,
        ):
            self.road.pedestrians.append(
                Pedestrian(
                    self.road,
                    self.crosswalks[cw],
                    along=along,
                    speed=speed,
                    forward=forward,
                    waits=waits,
                )
            )

    def _after_road_step(self) -> None:
        """Vehicles at the end of their route leave the scene, checked at every simulation step:
        checked once per decision, a vehicle could pass the end and turn onto the road's only
        successor (a U-turn onto the ego's lane)."""
        self.road.vehicles = [
            v
            for v in self.road.vehicles
            if v is self.vehicle
            or v.lane_index != v.destination_lane
            or v.lane.local_coordinates(v.position)[0] < v.lane.length - v.LENGTH
        ]

    def _lane_priority(self, vehicle) -> float:
        return vehicle.lane.priority

    def _route_index(self) -> int:
        """The ego's lane along its route: 0 the side road (or off the route), 1 the turn, 2 the
        exit."""
        route, lane = self.junction.ego_route, self.vehicle.lane_index
        return route.index(lane) if lane in route else 0

    def _manoeuvre_key(self) -> int:
        return self._route_index()

    def _ego_phase(self) -> int:
        travelled, mouth = self.route_progress()
        route_index, to_mouth = torch.tensor(self._route_index()), torch.tensor(mouth - travelled)
        return int(collision.junction_phase(route_index, to_mouth, self.params.at_line_distance))

    def reference_lanes(self) -> tuple[list, bool]:
        """The ego's route through the junction, without lateral offsets."""
        return list(self.junction.ego_route), False

    def view_window(self, ahead: float = 210.0) -> tuple[float, float, float, float]:
        """The junction, the side road and both crosswalks."""
        return -60.0, 60.0, -30.0, 50.0

    def caption(self) -> str:
        return (
            f"T-intersection, {self.params.vehicles_count} SVs, pedestrians (red) on two crosswalks"
        )

    def autopilot(self) -> YieldingVehicle:
        """IDM along the ego's route, yielding by priority and stopping for pedestrians."""
        old, route = self.vehicle, list(self.junction.ego_route)
        ego = YieldingVehicle(self.road, old.position, old.heading, old.speed, route=route)
        ego.enable_lane_change = False
        ego.destination_lane = route[-1]
        return ego

    # --- task ----------------------------------------------------------------------------
    def route_progress(self) -> tuple[float, float]:
        """(distance travelled along the ego route, distance of the junction mouth along it)."""
        ego, route = self.vehicle, self.junction.ego_route
        net = self.road.network
        index = ego.lane_index if ego.lane_index in route else route[0]
        k = route.index(index)
        before = sum(net.get_lane(r).length for r in route[:k])
        s = net.get_lane(index).local_coordinates(ego.position)[0]
        return before + s, net.get_lane(route[0]).length

    def wait_line(self) -> float:
        """Where a vehicle waits for a gap on the ego's route [m along it]: before the side
        road's crosswalk, which lies just before the junction mouth."""
        stops = self.road.crosswalk_stops[self.junction.ego_route[0]]
        return min(stop for _, stop in stops)

    def task_complete(self) -> bool:
        ego, route = self.vehicle, self.junction.ego_route
        if ego.lane_index != route[-1]:
            return False
        return ego.lane.local_coordinates(ego.position)[0] >= self.params.exit_distance

    def task_features(self) -> np.ndarray:
        net, route = self.road.network, self.junction.ego_route
        travelled, mouth = self.route_progress()
        exit_at = sum(net.get_lane(r).length for r in route[:-1]) + self.params.exit_distance
        scale = self.params.sensing_range
        return np.array([(exit_at - travelled) / scale, (mouth - travelled) / scale])
