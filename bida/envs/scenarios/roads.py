"""Road networks of the two scenarios, from highway-env's lane primitives.

Coordinates follow highway-env: x to the east, y *down* the screen (to the south), headings
clockwise on screen, traffic on the right. Lane ``(from, to, id)`` indexes name the junction
arms ``W``, ``E``, ``S``; ``Wj`` / ``Ej`` / ``Sj`` are the mouths of the junction.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from highway_env.road.lane import CircularLane, LineType, StraightLane
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import RoadNetwork
from highway_env.utils import are_polygons_intersecting, rotated_rectangles_intersect

from bida.envs.scenarios.pedestrians import CROSSWALK_LANES_AHEAD, Crosswalk, Pedestrian

LaneIndex = tuple[str, str, int]
N, C, S = LineType.NONE, LineType.CONTINUOUS, LineType.STRIPED
_STILL = np.zeros(2)
PREDICTION_STEP, PREDICTION_HORIZON = 0.25, 3.0
"""``RegulatedRoad.is_conflict_possible``'s default prediction step and horizon [s]."""


def highway_network(
    lanes: int, lane_width: float, length: float, speed_limit: float
) -> RoadNetwork:
    """A straight road of `lanes` parallel lanes, lane 0 on the left (smallest y)."""
    net = RoadNetwork()
    for i in range(lanes):
        y = i * lane_width
        line_types = (C if i == 0 else S, C if i == lanes - 1 else N)
        net.add_lane(
            "0",
            "1",
            StraightLane(
                [0.0, y],
                [length, y],
                width=lane_width,
                line_types=line_types,
                speed_limit=speed_limit,
            ),
        )
    return net


def highway_edges(lanes: int, lane_width: float, lane: int) -> tuple[float, float]:
    """The edges of :func:`highway_network`'s carriageway (as off-road is tested) as lateral
    offsets [m] from the centre of lane `lane`."""
    centre = lane * lane_width
    return -lane_width / 2 - centre, (lanes - 0.5) * lane_width - centre


@dataclass(frozen=True)
class TJunction:
    """Geometry of the T: main road along x (one lane each way), side road joining from the south.

    `mouth` is the distance [m] from the junction centre to where each arm enters the junction.
    """

    lane_width: float
    mouth: float
    arm_length: float
    side_length: float

    @property
    def ego_route(self) -> list[LaneIndex]:
        """Left turn from the side road onto the westbound lane, crossing the eastbound lane."""
        return [("S", "Sj", 0), ("Sj", "Wj", 0), ("Wj", "W", 0)]

    @property
    def route_names(self) -> tuple[str, ...]:
        """Surrounding-vehicle routes in a fixed order (their index is a route's id)."""
        return tuple(self.routes)

    def lane_length(self, lane: LaneIndex) -> float:
        return float(self._lengths[lane])

    @cached_property
    def _lengths(self) -> dict[LaneIndex, float]:
        net = self.network(speed_limit=1.0)
        return {
            (a, b, i): lane.length
            for a, ends in net.graph.items()
            for b, lanes in ends.items()
            for i, lane in enumerate(lanes)
        }

    @property
    def routes(self) -> dict[str, list[LaneIndex]]:
        """Surrounding-vehicle routes by name."""
        return {
            "eastbound": [("W", "Wj", 0), ("Wj", "Ej", 0), ("Ej", "E", 0)],
            "westbound": [("E", "Ej", 0), ("Ej", "Wj", 0), ("Wj", "W", 0)],
            "east_right_into_side": [("W", "Wj", 0), ("Wj", "Sj", 0), ("Sj", "S", 0)],
            "west_left_into_side": [("E", "Ej", 0), ("Ej", "Sj", 0), ("Sj", "S", 0)],
            "side_right_out": [("S", "Sj", 0), ("Sj", "Ej", 0), ("Ej", "E", 0)],
        }

    def network(self, speed_limit: float) -> RoadNetwork:
        w, d = self.lane_width, self.mouth
        half = w / 2
        main, side = 3, 1  # priorities: main road over the side road, left turns one below

        def straight(a, b, start, end, priority, lines=(S, C)):
            net.add_lane(
                a,
                b,
                StraightLane(
                    start,
                    end,
                    width=w,
                    line_types=lines,
                    priority=priority,
                    speed_limit=speed_limit,
                ),
            )

        def arc(a, b, center, radius, phases, clockwise, priority):
            net.add_lane(
                a,
                b,
                CircularLane(
                    center,
                    radius,
                    phases[0],
                    phases[1],
                    clockwise=clockwise,
                    width=w,
                    line_types=(N, N),
                    priority=priority,
                    speed_limit=speed_limit,
                ),
            )

        net = RoadNetwork()
        far_w, far_e, far_s = -d - self.arm_length, d + self.arm_length, d + self.side_length
        straight("W", "Wj", [far_w, half], [-d, half], main)
        straight("Wj", "Ej", [-d, half], [d, half], main, (N, N))
        straight("Ej", "E", [d, half], [far_e, half], main)
        straight("E", "Ej", [far_e, -half], [d, -half], main)
        straight("Ej", "Wj", [d, -half], [-d, -half], main, (N, N))
        straight("Wj", "W", [-d, -half], [far_w, -half], main)
        straight("S", "Sj", [half, far_s], [half, d], side)
        straight("Sj", "S", [-half, d], [-half, far_s], side)
        arc("Wj", "Sj", [-d, d], d - half, (-np.pi / 2, 0.0), True, main)
        arc("Ej", "Sj", [d, d], d + half, (-np.pi / 2, -np.pi), False, main - 1)
        arc("Sj", "Wj", [-d, d], d + half, (0.0, -np.pi / 2), False, side - 1)
        arc("Sj", "Ej", [d, d], d - half, (np.pi, 3 * np.pi / 2), True, side)
        return net

    def crosswalks(self, width: float, kerb: float) -> list[Crosswalk]:
        """One crosswalk across the side road and one across the main road's west arm."""
        w, d = self.lane_width, self.mouth
        offset = d + width / 2 + 1.0
        span = 2 * (w + kerb)
        return [
            Crosswalk(
                "side",
                np.array([-w - kerb, offset]),
                np.array([w + kerb, offset]),
                width,
                kerb,
                span - kerb,
            ),
            Crosswalk(
                "west",
                np.array([-offset, w + kerb]),
                np.array([-offset, -w - kerb]),
                width,
                kerb,
                span - kerb,
            ),
        ]


class JunctionRoad(RegulatedRoad):
    """highway-env's priority-regulated road, with pedestrians on crosswalks.

    Vehicles crash into pedestrians, and :class:`~bida.envs.traffic.YieldingVehicle` asks
    :meth:`distance_to_occupied_crosswalk` where to stop for them. Each yielding vehicle records
    whom it yields to (``yield_to``), so a braking caused by the ego can be told apart.
    """

    pedestrians: list[Pedestrian]
    crosswalk_stops: dict[LaneIndex, list[tuple[Crosswalk, float]]]
    approach_margin: float

    def setup_crosswalks(self, crosswalks: list[Crosswalk], approach_margin: float) -> None:
        """Index, for every lane, where it must stop before each crosswalk it crosses; a
        pedestrian within `approach_margin` of the carriageway, walking to it, occupies it."""
        self.approach_margin = approach_margin
        self.pedestrians = []
        self.crosswalk_stops = {}
        for _from, to_dict in self.network.graph.items():
            for _to, lanes in to_dict.items():
                for i, lane in enumerate(lanes):
                    stops = []
                    for cw in crosswalks:
                        s = _crossing_point(lane, cw)
                        if s is not None:
                            stops.append((cw, s - cw.width / 2))
                    self.crosswalk_stops[(_from, _to, i)] = stops

    def crosswalk_occupied(self, crosswalk: Crosswalk) -> bool:
        return any(
            p.crosswalk is crosswalk and p.approaching(self.approach_margin)
            for p in self.pedestrians
        )

    def distance_to_occupied_crosswalk(self, vehicle) -> float | None:
        """Distance [m] from `vehicle`'s centre to the next stop line of an occupied crosswalk on
        its current lane or the next ``CROSSWALK_LANES_AHEAD`` of its route, or None when its way
        is clear."""
        lane_index = vehicle.lane_index
        s = vehicle.lane.local_coordinates(vehicle.position)[0]
        offset = -s
        candidates = [lane_index]
        route = getattr(vehicle, "route", None) or []
        ahead = route[route.index(lane_index) + 1 :] if lane_index in route else route
        candidates.extend(ahead[:CROSSWALK_LANES_AHEAD])
        for index in candidates:
            for cw, stop in self.crosswalk_stops.get(index, []):
                distance = offset + stop
                if distance > -vehicle.LENGTH / 2 and self.crosswalk_occupied(cw):
                    return max(distance, 0.0)
            offset += self.network.get_lane(index).length
        return None

    def respect_priorities(self, v1, v2):
        """highway-env's rule, but for a deliberate deviation (both backends; the world's
        :mod:`bida.envs.world.regulation` says why): of two vehicles on different lanes where
        one already stands in the other's predicted path and not the other way round, the
        other one yields."""
        first_in_path, second_in_path = _in_path(v1, v2), _in_path(v2, v1)
        if v1.lane_index != v2.lane_index and first_in_path != second_in_path:
            yielding = v2 if first_in_path else v1
        else:
            yielding = RegulatedRoad.respect_priorities(v1, v2)
        if yielding is not None:
            yielding.yield_to = v2 if yielding is v1 else v1
        return yielding

    def step(self, dt: float) -> None:
        super().step(dt)
        for pedestrian in self.pedestrians:
            pedestrian.step(dt)
        for vehicle in self.vehicles:
            for pedestrian in self.pedestrians:
                if _touching(vehicle, pedestrian):
                    vehicle.crashed = True
                    pedestrian.hit = True


def _in_path(standing, moving) -> bool:
    """Whether `standing`'s box now meets `moving`'s along its constant-speed prediction
    (``RegulatedRoad.is_conflict_possible``'s times, boxes and pre-check)."""
    times = np.arange(PREDICTION_STEP, PREDICTION_HORIZON, PREDICTION_STEP)
    positions, headings = moving.predict_trajectory_constant_speed(times)
    box = (standing.position, 1.5 * standing.LENGTH, 0.9 * standing.WIDTH, standing.heading)
    for position, heading in zip(positions, headings, strict=True):
        if np.linalg.norm(position - standing.position) > standing.LENGTH:
            continue
        if rotated_rectangles_intersect(
            box, (position, 1.5 * moving.LENGTH, 0.9 * moving.WIDTH, heading)
        ):
            return True
    return False


def _touching(vehicle, pedestrian) -> bool:
    reach = (vehicle.diagonal + pedestrian.diagonal) / 2
    if np.linalg.norm(vehicle.position - pedestrian.position) > reach:
        return False
    return bool(
        are_polygons_intersecting(vehicle.polygon(), pedestrian.polygon(), _STILL, _STILL)[0]
    )


def _crossing_point(lane, crosswalk: Crosswalk, step: float = 0.5) -> float | None:
    """Longitudinal coordinate where `lane`'s centreline crosses `crosswalk`, if it does."""
    for s in np.arange(0.0, lane.length, step):
        p = lane.position(s, 0.0)
        rel = p - crosswalk.start
        along = rel @ crosswalk.direction
        across = abs(rel[0] * crosswalk.direction[1] - rel[1] * crosswalk.direction[0])
        if crosswalk.road_from <= along <= crosswalk.road_to and across <= crosswalk.width / 2:
            return float(s)
    return None
