"""A highway-env road network as tensors: straight and circular lanes, vectorised.

Lanes are numbered in the network's iteration order (the order highway-env's
``get_closest_lane_index`` scans them, so ties resolve alike). Every function takes lane ids
and positions of any matching batch shape; the formulas are those of ``StraightLane`` and
``CircularLane``.
"""

from __future__ import annotations

import math

import torch
from highway_env.road.lane import AbstractLane, CircularLane, StraightLane
from highway_env.road.road import RoadNetwork
from torch import Tensor

from bida.envs.world.models import wrap_to_pi

LANE_LENGTH_MARGIN = AbstractLane.VEHICLE_LENGTH  # highway-env's on-lane / after-end margin [m]


ROUTE = 3
"""Lanes per route of the T (a route is a row of lane ids; ``route_pos == ROUTE``: used up)."""
ROUTE_SAMPLE = 0.1
"""[m]: the spacing of :class:`RoutePoses`' samples (linear between them: off an arc of radius
r by at most ROUTE_SAMPLE^2 / (8 r), 0.1 mm at 10 m)."""


class LaneTable:
    """Parameters of every lane of `network` as ``[L]`` tensors; ``index[(from, to, id)]`` is a
    lane's id."""

    def __init__(self, network: RoadNetwork, dtype: torch.dtype, device: torch.device) -> None:
        self.index: dict[tuple[str, str, int], int] = {}
        rows = []
        for a, ends in network.graph.items():
            for b, lanes in ends.items():
                for i, lane in enumerate(lanes):
                    self.index[(a, b, i)] = len(rows)
                    rows.append(_lane_row(lane))
        table = torch.tensor(rows, dtype=dtype, device=device)
        (
            self.is_arc,
            self.start_x,
            self.start_y,
            self.dir_x,
            self.dir_y,
            self.radius,
            self.phase,
            self.sense,
            self.length,
            self.width,
            self.priority,
            self.speed_limit,
        ) = table.unbind(-1)
        self.is_arc = self.is_arc.bool()
        self.heading0 = torch.atan2(self.dir_y, self.dir_x)
        self.count = len(rows)
        self._table = torch.stack(
            [
                self.start_x,
                self.start_y,
                self.dir_x,
                self.dir_y,
                self.radius.clamp(min=1e-9),
                self.phase,
                self.sense,
                self.is_arc.to(dtype),
                self.heading0,
                self.width,
                self.length,
            ]
        )  # [11, L]

    def _params(self, lane: Tensor, rows: slice) -> Tensor:
        """The parameters `rows` of the table ``[K, *lane.shape]`` of lanes `lane`, one
        contiguous row each (an ``index_select``: several times faster than advanced indexing
        on large index sets)."""
        table = self._table[rows]
        return table.index_select(1, lane.reshape(-1)).view(len(table), *lane.shape)

    def local_coordinates(self, lane: Tensor, x: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
        """(longitudinal, lateral) of points (x, y) in lanes `lane` (broadcast)."""
        start_x, start_y, ux, uy, radius, phase, sense, arc = self._params(lane, slice(8))
        dx, dy = x - start_x, y - start_y
        straight_s, straight_r = dx * ux + dy * uy, -dx * uy + dy * ux
        phi = phase + wrap_to_pi(torch.atan2(dy, dx) - phase)
        arc_s = sense * (phi - phase) * radius
        arc_r = sense * (radius - torch.hypot(dx, dy))
        return _by_kind(arc, arc_s, straight_s), _by_kind(arc, arc_r, straight_r)

    def heading_at(self, lane: Tensor, s: Tensor) -> Tensor:
        """The lane's heading at longitudinal positions `s` (broadcast `lane` against `s`)."""
        return _heading(s, *self._params(lane, slice(4, 9)))

    def pose(self, lane: Tensor, s: Tensor, lateral: Tensor | float = 0.0):
        """World (x, y) and the lane's heading at lane coordinates (broadcast `lane` against
        `s`)."""
        params = self._params(lane, slice(9))
        start_x, start_y, ux, uy, radius, phase, sense, arc, _ = params
        sx = start_x + s * ux - lateral * uy
        sy = start_y + s * uy + lateral * ux
        phi = sense * s / radius + phase
        reach = radius - lateral * sense
        x = _by_kind(arc, start_x + reach * torch.cos(phi), sx)
        y = _by_kind(arc, start_y + reach * torch.sin(phi), sy)
        return x, y, _heading(s, *params[4:9])

    def on_lane(self, lane: Tensor, s: Tensor, r: Tensor, margin: float = 0.0) -> Tensor:
        width, length = self._params(lane, slice(9, 11))
        return (
            (r.abs() <= width / 2 + margin)
            & (s >= -LANE_LENGTH_MARGIN)
            & (s < length + LANE_LENGTH_MARGIN)
        )

    def after_end(self, lane: Tensor, s: Tensor) -> Tensor:
        return s > self.length[lane] - LANE_LENGTH_MARGIN / 2

    def closest(self, x: Tensor, y: Tensor, heading: Tensor) -> Tensor:
        """highway-env's ``get_closest_lane_index``: the lane minimising |lateral| + distance
        beyond its ends + |heading error| (first lane on ties)."""
        lanes = torch.arange(self.count, device=x.device)
        s, r = self.local_coordinates(lanes, x[..., None], y[..., None])
        return self.closest_from(s, r, heading)

    def closest_from(self, s: Tensor, r: Tensor, heading: Tensor) -> Tensor:
        """:meth:`closest` from the coordinates ``[..., L]`` on every lane."""
        lanes = torch.arange(self.count, device=s.device)
        angle = wrap_to_pi(heading[..., None] - self.heading_at(lanes, s)).abs()
        beyond = (s - self.length).clamp(min=0) + (-s).clamp(min=0)
        return (r.abs() + beyond + angle).argmin(-1)


def route_starts(lanes: LaneTable, routes: Tensor) -> Tensor:
    """Where each lane of routes `routes` ``[..., ROUTE]`` starts along the route (inf for the
    repeats past its end)."""
    length = lanes.length[routes]
    starts = torch.cat([torch.zeros_like(length[..., :1]), length[..., :-1].cumsum(-1)], -1)
    repeat = torch.cat(
        [torch.zeros_like(routes[..., :1], dtype=torch.bool), routes[..., 1:] == routes[..., :-1]],
        -1,
    )
    return torch.where(repeat, math.inf, starts)


def route_pose(
    lanes: LaneTable, routes: Tensor, starts: Tensor, s: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """(x, y, heading) at coordinates `s` along routes `routes` (lane centres): on the last lane
    whose start `s` has passed (`starts` increase; elementwise, no gather on `s`'s shape)."""
    lane, start = routes[..., 0], starts[..., 0]
    for k in range(1, ROUTE):
        past = s >= starts[..., k]
        lane, start = (
            torch.where(past, routes[..., k], lane),
            torch.where(past, starts[..., k], start),
        )
    return lanes.pose(lane, s - start)


class RoutePoses:
    """:func:`route_pose` along fixed routes ``[R, ROUTE]`` from samples every ``ROUTE_SAMPLE``
    m over [-`before`, the longest route + `after`], linear between them and beyond: a few
    gathers per query where :func:`route_pose` evaluates each lane's formulas (the T's priority
    rule queries 11 times per vehicle and decision). Headings are unwrapped along a route."""

    def __init__(self, lanes: LaneTable, routes: Tensor, before: float, after: float) -> None:
        starts = route_starts(lanes, routes)
        ends = torch.where(starts.isfinite(), starts + lanes.length[routes], 0.0)
        s = torch.arange(
            -before,
            float(ends.max()) + after,
            ROUTE_SAMPLE,
            dtype=starts.dtype,
            device=starts.device,
        )
        x, y, heading = route_pose(lanes, routes[:, None], starts[:, None], s)  # [R, S]
        turn = wrap_to_pi(heading.diff(dim=1)).double().cumsum(1)
        heading = torch.cat([heading[:, :1], heading[:, :1] + turn.to(heading.dtype)], 1)
        self.first, self.samples = -before, len(s)
        self.table = torch.stack([x, y, heading]).flatten(1)  # [3, R * S]

    def pose(self, route: Tensor | int, s: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(x, y, heading) at coordinates `s` along routes `route` (broadcast against `s`)."""
        u = (s - self.first) / ROUTE_SAMPLE
        below = u.floor().clamp(0, self.samples - 2)
        flat = (below.long() + route * self.samples).reshape(-1)
        fraction = (u - below).reshape(1, -1)
        pose = torch.lerp(
            self.table.index_select(1, flat), self.table.index_select(1, flat + 1), fraction
        )
        return tuple(pose.view(3, *s.shape))  # type: ignore[return-value]


def route_index(route: Tensor, lane: Tensor) -> Tensor:
    """Where lanes `lane` ``[...]`` are along `route` ``[R]`` (0 for a lane off the route: at
    the T the side road, the turn, the exit are 0, 1, 2)."""
    return (route == lane[..., None]).long().argmax(-1)


def _heading(
    s: Tensor, radius: Tensor, phase: Tensor, sense: Tensor, arc: Tensor, heading0: Tensor
) -> Tensor:
    """A lane's heading at `s`: the tangent of an arc, the direction of a straight lane."""
    return _by_kind(arc, sense * s / radius + phase + torch.pi / 2 * sense, heading0)


def _by_kind(arc: Tensor, on_arc: Tensor, straight: Tensor) -> Tensor:
    """``where(arc, on_arc, straight)`` for the 0 / 1 flags `arc` and finite values (both
    formulas are finite on every lane: the radius is floored): ``lerp`` is exact at weights 0
    and 1, and several times faster than ``where`` on large CPU tensors."""
    return torch.lerp(straight, on_arc, arc)


def _lane_row(lane) -> list[float]:
    """``[is_arc, start/centre x, y, direction x, y, radius, start phase, sense, length, width,
    priority, speed limit]``."""
    common = [lane.length, lane.width, lane.priority, lane.speed_limit]
    if isinstance(lane, CircularLane):
        cx, cy = lane.center
        return [1.0, cx, cy, 1.0, 0.0, lane.radius, lane.start_phase, lane.direction, *common]
    if isinstance(lane, StraightLane):
        (sx, sy), (ux, uy) = lane.start, lane.direction
        return [0.0, sx, sy, ux, uy, 1.0, 0.0, 1.0, *common]
    raise TypeError(f"no tensor form for {type(lane).__name__}")
