"""Reactive prediction of the road users other than the ego: they react to it (IDM behind it,
the T's priority rule against it), predicted from what the ego observes only.

Observed: positions, speeds, headings, the lane each vehicle is on (highway-env's closest lane
by position and heading), which crosswalk a pedestrian is on and where. Never read: the
simulator's hidden draws (desired speeds, IDM / MOBIL parameters, routes, MOBIL timers, the
pedestrians' walking speeds while they stand and their kerb waits). Estimated instead:

* desired speed: a vehicle's speed when the prediction starts (it cruises); at the T its lane's
  limit where it is held (slower than ``HELD_BELOW``: by a yield, a leader, a crosswalk) or
  still accelerating (its acceleration, observable as the change of its speed, above
  ``ACCELERATING``). Leaders taken at the limit (the estimate before) pulled away in the
  prediction from an ego that then ran into them at the T's exit;
* IDM with highway-env's nominal exponent ``IDMVehicle.DELTA`` (the world draws one per
  vehicle), at most ``ACC_MAX`` either way;
* no lane change is decided (MOBIL's parameters and timers are hidden): a highway vehicle ends
  on the lane its heading reaches within ``LANE_CHANGE_LOOKAHEAD``, but no further than the
  next lane centre it moves towards (MOBIL changes one lane at a time; mid-change, highway-env's
  steering holds headings of ~0.35 rad, which the lookahead alone carried across the next
  lane into the ego's), and converges to its centre at the lane-keeping rate; a vehicle sees
  the ego where the world's do (on its lane; at the T on its current lane, and on its route's
  next one once past the current one's end), found anew at every step; its leader among the
  others is the one ahead on its lane (its route at the T) when the prediction starts, for the
  whole prediction (IDM does not overtake);
* at the T a vehicle keeps the first route through its lane in ``TJunction.routes``' order
  (straight on before turning: no indicator is observed), steered along it by the world's
  lane-keeping controller (highway-env's ``steering_control``: from its observed pose, so a
  vehicle that takes a tight turn fast runs wide of it as in the world); where two
  routes share its lane, a ghost of it takes the other one, for the ego's contacts and
  clearance only (not in the observation, the priority rule or anyone's IDM), so that the ego
  does not stand in the path of a turn it cannot rule out; and the priority rule
  (:func:`~bida.envs.world.regulation.priority_yields`, the world's) runs once per decision over
  the ego and the vehicles, the ego a road user that never yields;
* a pedestrian walks its crosswalk at its speed in the direction it faces and stands at the far
  kerb; a standing one (its kerb wait is hidden) is predicted to stand. Predicting it to step
  out at once froze the ego: on development seeds 1000-1029 at the T (8 SVs) BIDA timed out in
  27 of 30 episodes, 26 of them without leaving its start, against 13 of 30 with standing
  pedestrians (docs/benchmarks.md). A walking one keeps the world's rule
  (:func:`~bida.envs.world.pedestrians.steps_blocked`): no step towards a vehicle within
  touching distance, none off the kerb in front of the ego or a vehicle that could not stop.

* a crashed vehicle (a wreck, observed) slides on along its heading, braking as the world's
  (highway-env's ``clip_actions``: no steering, deceleration equal to its speed);
* vehicles stop for busy crosswalks as the world's (``JunctionRoad``): at the stop line of the
  nearest crosswalk on their current lane or the next two of their route with a pedestrian on
  it or walking up to it, by the pedestrians as predicted.

Not modelled: departing vehicles leaving the scene (they drive on past their route's end).

Fields are dicts of tensors: *fixed* ones (``[..., M]``, constant over a prediction) broadcast
against *moving* ones (``[..., M]``, what a step advances); the ego's are ``[...]``.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.core.config import HighwayConfig
from bida.envs.core.metrics import braking_caused
from bida.envs.scenarios.pedestrians import CROSSWALK_LANES_AHEAD
from bida.envs.world.intersection import IntersectionWorld
from bida.envs.world.lanes import (
    LANE_LENGTH_MARGIN,
    ROUTE,
    RoutePoses,
    route_index,
    route_starts,
)
from bida.envs.world.models import (
    MODEL,
    NEIGHBOUR_MARGIN,
    bicycle_step,
    gather,
    idm_free_acceleration,
    idm_interaction,
    lane_keeping_steering,
    steering_speed,
    stop_line_acceleration,
    wrap_to_pi,
)
from bida.envs.world.pedestrians import (
    entering_carriageway,
    nearest_stop_line,
    occupied_crosswalks,
    steps_blocked,
)
from bida.envs.world.regulation import PREDICTION_TIMES, RuleInputs, priority_yields

Fields = dict[str, Tensor]

LANE_CHANGE_LOOKAHEAD = 1.0
"""[s]: a highway vehicle's lane is the one its heading reaches this far ahead"""
ON_CENTRE = 0.05
"""[m]: a highway vehicle this close to a lane's centre may be leaving it either way"""
HELD_BELOW = 5.0
"""[m/s]: a T vehicle slower than this is held (by a yield, a leader, a crosswalk): its desired
speed is taken as its lane's limit"""
STEERING_DT = 0.125
"""[s]: the longest step over which the T vehicles' lane keeping is integrated (its heading gain
``MODEL.kp_heading`` times the step stays below 1; longer steps are split)"""
ACCELERATING = 0.1
"""[m/s^2]: a T vehicle accelerating harder is below its desired speed: taken as the limit"""
ROUTE_BEFORE, ROUTE_AFTER = 20.0, 150.0
"""[m]: how far before a route's start and past its end its poses are sampled (beyond, they
go on straight: the T's routes start and end on straight lanes)"""


def _ahead_of(along: Tensor, same: Tensor) -> Tensor:
    """Each road user's leader ``[..., i]`` (-1 when none): the nearest j with ``same[..., i, j]``
    and ``along[..., i, j]`` (j's coordinate on i's path minus i's) >= 0, j != i."""
    n = along.shape[-1]
    if n == 0:
        return torch.zeros(along.shape[:-1], dtype=torch.long, device=along.device)
    eye = torch.eye(n, dtype=torch.bool, device=along.device)
    gap = torch.where(same & ~eye & (along >= 0), along, torch.full_like(along, math.inf))
    nearest, leader = gap.min(-1)
    return torch.where(nearest.isfinite(), leader, -1)


def _follow(
    fixed: Fields,
    s: Tensor,
    v: Tensor,
    ego_gap: Tensor,
    ego: Fields,
    heading: Tensor,
    free: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """IDM accelerations ``[..., M]`` of road users at path coordinates `s` with speeds `v`
    behind their fixed leaders or the ego (`ego_gap`: its distance ahead on their path, inf
    where it is not on it), and whether the ego is the one they follow; `free`: their free-road
    term, when already known."""
    leader = fixed["leader"].expand_as(s)
    has = leader >= 0
    gap = gather(s, leader) + fixed["offset"] - s
    behind_ego = ego_gap.isfinite() & (~has | (ego_gap < gap))
    if free is None:
        free = idm_free_acceleration(MODEL.delta, v, fixed["desired"])
    accel = free - idm_interaction(
        v,
        torch.where(behind_ego, ego_gap, gap),
        torch.where(behind_ego, ego["speed"][..., None], gather(v, leader)),
        torch.where(behind_ego, ego["heading"][..., None], gather(heading, leader)) - heading,
        has | behind_ego,
    )
    return accel.clamp(-MODEL.acc_max, MODEL.acc_max), behind_ego


def braking_sum(
    accel: Tensor, caused: Tensor, x: Tensor, y: Tensor, ego: Fields, present: Tensor, radius: float
) -> Tensor:
    """Eq. 8's sum ``[...]`` of the decelerations the ego causes (the worlds' rule,
    :func:`~bida.envs.core.metrics.braking_caused`)."""
    dx, dy = x - ego["x"][..., None], y - ego["y"][..., None]
    braking = braking_caused(accel, caused & present, dx, dy, radius)
    return torch.where(braking, accel, torch.zeros_like(accel)).sum(-1)


class HighwayReaction:
    """The highway's vehicles along their lanes, IDM behind each other and behind the ego."""

    def __init__(self, p: HighwayConfig) -> None:
        self.p = p

    def observe(self, state: TensorDict) -> tuple[Fields, Fields]:
        """Fixed and moving fields ``[B, M]`` of the vehicles in columns 1.. of world states."""
        p, w = self.p, self.p.lane_width
        x, y, heading, speed = (state[key][:, 1:] for key in ("x", "y", "heading", "speed"))
        present = state["present"][:, 1:]
        reach = y + speed * torch.sin(heading) * LANE_CHANGE_LOOKAHEAD
        nearest = (torch.floor((y - ON_CENTRE) / w), torch.ceil((y + ON_CENTRE) / w))
        lane = torch.round(reach / w).clamp(*nearest).clamp(0, p.lanes - 1)
        same = (lane[..., :, None] == lane[..., None, :]) & present[..., None, :]
        leader = _ahead_of(x[..., None, :] - x[..., :, None], same)
        fixed = {
            "lane_y": lane * w,
            "desired": speed.clone(),
            "leader": leader,
            "offset": torch.zeros_like(x),
            "present": present,
        }
        return fixed, {"x": x.clone(), "y": y.clone(), "speed": speed.clone()}

    def decide(self, fixed: Fields, moving: Fields, ego: Fields) -> None:
        """Nothing is decided once per decision on the highway."""

    def step(self, fixed: Fields, moving: Fields, ego: Fields, dt: float) -> Tensor:
        """Advance `moving` by `dt` (in place) beside the ego at its new pose; the braking it
        causes (eq. 8's sum)."""
        x, y, v = moving["x"], moving["y"], moving["speed"]
        heading = self._heading(fixed, y, v)
        ego_gap = ego["x"][..., None] - x
        on_lane = (ego["y"][..., None] - fixed["lane_y"]).abs() <= (
            self.p.lane_width / 2 + NEIGHBOUR_MARGIN
        )
        ego_gap = torch.where(on_lane & (ego_gap >= 0), ego_gap, torch.full_like(x, math.inf))
        accel, behind_ego = _follow(fixed, x, v, ego_gap, ego, heading)
        moving["x"] = x + v * torch.cos(heading) * dt
        moving["y"] = y + (fixed["lane_y"] - y) * min(1.0, MODEL.kp_lateral * dt)
        moving["speed"] = (v + accel * dt).clamp(min=0)
        radius = self.p.interaction_radius
        return braking_sum(accel, behind_ego, x, y, ego, fixed["present"], radius)

    def poses(self, fixed: Fields, moving: Fields) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(x, y, heading, speed) ``[..., M]`` of the vehicles."""
        y, v = moving["y"], moving["speed"]
        return moving["x"], y, self._heading(fixed, y, v).expand_as(y), v

    def contact_poses(self, fixed: Fields, moving: Fields) -> tuple[Tensor, Tensor, Tensor]:
        """(x, y, heading) of what the ego must not touch: the vehicles."""
        return self.poses(fixed, moving)[:3]

    @staticmethod
    def contact_boxes(
        fixed: Fields, present: Tensor, length: Tensor, width: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(present, length, width) of the road users of :meth:`contact_poses`."""
        return present, length, width

    @staticmethod
    def _heading(fixed: Fields, y: Tensor, v: Tensor) -> Tensor:
        lateral = MODEL.kp_lateral * (fixed["lane_y"] - y)
        return torch.atan2(lateral, v.clamp(min=1.0)).clamp(-math.pi / 4, math.pi / 4)


class IntersectionReaction:
    """The T's vehicles along their inferred routes (IDM, the priority rule) and its pedestrians
    along their crosswalks, built on the world's road tables."""

    def __init__(self, world: IntersectionWorld) -> None:
        self.p, self.lanes = world.p, world.lanes
        self.cw_start, self.cw_dir, self.cw_length = world.cw_start, world.cw_dir, world.cw_length
        self.cw_from, self.cw_to = world.cw_from, world.cw_to
        self.stops, self.crosswalks = world.stops, len(world.crosswalks)
        self.approach_margin = world.p.pedestrian_approach_margin
        self.times = world.times
        self.rest = self._rest_of_route(world, 0)
        self.turn = self._rest_of_route(world, 1)
        self.cw_stop, self.cw_slot = self._stop_lines_on_route(world)
        self.ego_route = world.ego_route
        self.ego_starts = route_starts(self.lanes, world.ego_route)
        # the routes' poses: from lane l the rest of its route (id l), of its other route (the
        # ghosts', id L + l), the ego's (id 2 L)
        routes = torch.cat([self.rest, self.turn, self.ego_route[None]])
        self.routes = RoutePoses(self.lanes, routes, ROUTE_BEFORE, ROUTE_AFTER)
        self.ego_route_id = 2 * self.lanes.count
        self.every_lane = torch.arange(self.lanes.count, device=world.device)
        self.slots = torch.arange(ROUTE, device=world.device)

    def _rest_of_route(self, world: IntersectionWorld, nth: int) -> Tensor:
        """``[L, ROUTE]``: from each lane, the rest of the `nth` SV route through it (the first
        where fewer pass; the lane repeated past the route's end, or alone where none passes)."""
        rows = []
        routes = world.routes.tolist()
        for lane in range(self.lanes.count):
            through = [r for r in routes if lane in r] or [[lane]]
            route = through[nth] if nth < len(through) else through[0]
            rest = route[route.index(lane) :]
            rows.append(rest + [rest[-1]] * (ROUTE - len(rest)))
        return torch.tensor(rows, dtype=torch.long, device=world.device)

    def _stop_lines_on_route(self, world: IntersectionWorld) -> tuple[Tensor, Tensor]:
        """``[L, C]`` each: from each lane, where along the rest of its route each crosswalk's
        stop line is (nan: not crossed), and on which of the route's lanes (its slot)."""
        on_route = route_starts(self.lanes, self.rest)[..., None] + world.stops[self.rest]
        crossed = on_route.isfinite()  # [L, ROUTE, C]; the repeats past the route's end: inf
        if (crossed.sum(1) > 1).any():
            raise ValueError("a vehicle route of the T crosses a crosswalk more than once")
        slot = crossed.long().argmax(1)
        stop = on_route.gather(1, slot[:, None]).squeeze(1)
        return torch.where(crossed.any(1), stop, math.nan), slot

    def observe(self, state: TensorDict) -> tuple[Fields, Fields]:
        """Fixed and moving fields ``[B, M]`` of the vehicles (columns 1..) and the pedestrians
        of world states."""
        lanes = self.lanes
        x, y, heading, speed = (state[key][:, 1:] for key in ("x", "y", "heading", "speed"))
        present, lane = state["present"][:, 1:], state["lane"][:, 1:]
        wreck = state["crashed"][:, 1:] & present
        rest = self.rest[lane]  # [B, M, ROUTE]
        starts = route_starts(lanes, rest)
        along, _ = lanes.local_coordinates(lane, x, y)
        # j's coordinate on i's route: where j's lane appears in it
        match = rest[:, :, None, :] == lane[:, None, :, None]  # [B, i, j, k]
        k = match.long().argmax(-1)
        on_path = starts[:, :, None, :].expand_as(match).gather(-1, k[..., None])[..., 0]
        j_on_i = on_path + along[:, None, :]
        same = match.any(-1) & present[:, None, :]
        leader = _ahead_of(j_on_i - along[:, :, None], same)
        offset = gather(j_on_i - along[:, None, :], leader[..., None])[..., 0]
        walking = state["walk_v"] > 0
        cw = state["walk_crosswalk"]
        sign = torch.where(state["walk_forward"], 1.0, -1.0).to(x.dtype)
        turn = self.turn[lane]
        limit = lanes.speed_limit[lane]
        cruising = (speed >= HELD_BELOW) & (state["accel"][:, 1:] <= ACCELERATING)
        # the priority rule's road users: the ego (column 0, who never yields), the vehicles
        users_present = _with_ego(present.new_ones(len(present)), present)
        regulated = torch.ones_like(users_present)
        regulated[:, 0] = False
        fixed = {
            "rest": rest,
            "starts": starts,
            "route_id": lane,
            # the other route from a lane two routes share (no indicator is observed): a ghost
            # of the vehicle takes it, for the ego's contacts only
            "turn_id": lane + lanes.count,
            "ghost": present & ~wreck & (turn != rest).any(-1),
            "wreck": wreck,
            "desired": torch.where(cruising, speed, limit),
            # where on its route each crosswalk's stop line is (nan: not crossed), on which lane
            "cw_stop": self.cw_stop[lane],
            "cw_slot": self.cw_slot[lane],
            "leader": leader,
            "offset": offset,
            "present": present,
            "present_with_ego": users_present,
            "regulated": regulated,
            "cw": cw,
            "walk_sign": sign,
            "walk_forward": state["walk_forward"],
            # each pedestrian's crosswalk: start, direction, length, carriageway, far kerb
            "walk_x0": self.cw_start[cw, 0],
            "walk_y0": self.cw_start[cw, 1],
            "walk_ux": self.cw_dir[cw, 0],
            "walk_uy": self.cw_dir[cw, 1],
            "walk_length": self.cw_length[cw],
            "walk_from": self.cw_from[cw],
            "walk_to": self.cw_to[cw],
            "walk_end": torch.where(sign > 0, self.cw_length[cw], 0.0),
            "walk_heading": torch.atan2(sign * self.cw_dir[cw, 1], sign * self.cw_dir[cw, 0]),
            "walk_speed": torch.where(walking, state["walk_v"], torch.zeros_like(state["walk_v"])),
        }
        moving = {
            "s": along.clone(),
            "speed": speed.clone(),
            "x": x.clone(),
            "y": y.clone(),
            "heading": heading.clone(),
            "yielding": torch.zeros_like(present),
            "yield_to": torch.full_like(lane, -1),
            "walk_along": state["walk_along"].clone(),
        }
        moving["busy"] = self._busy_crosswalks(fixed, moving)
        return fixed, moving

    def decide(self, fixed: Fields, moving: Fields, ego: Fields) -> None:
        """The priority rule over the ego (column 0) and the vehicles: who yields this decision
        (``yield_to`` 0: to the ego)."""
        s = moving["s"]
        ego_s, ego_lane = self._ego_on_route(ego)
        rest = fixed["rest"].expand(*s.shape, ROUTE)
        lane = rest.gather(-1, _segment(fixed["starts"], s)[..., None])[..., 0]
        ids = _with_ego(torch.full_like(ego_lane, self.ego_route_id), fixed["route_id"])
        speed = _with_ego(ego["speed"], moving["speed"])
        lanes = _with_ego(ego_lane, lane)
        ahead = _with_ego(ego_s, s) + speed * self.times.view(-1, *[1] * s.dim())  # [T, ...]
        yielding, to = priority_yields(
            RuleInputs(
                *self.routes.pose(ids, ahead),
                *(_with_ego(ego[key], moving[key]) for key in ("x", "y", "heading")),
                self.lanes.priority[lanes],
                fixed["present_with_ego"],
                fixed["regulated"],
                lanes,
            )
        )
        moving["yielding"], moving["yield_to"] = yielding[..., 1:], to[..., 1:]

    def step(self, fixed: Fields, moving: Fields, ego: Fields, dt: float) -> Tensor:
        """Advance `moving` by `dt` (in place) beside the ego at its new pose; the braking it
        causes (eq. 8's sum)."""
        lanes, v = self.lanes, moving["speed"]
        x, y, heading = moving["x"], moving["y"], moving["heading"]
        rest = fixed["rest"].expand(*v.shape, ROUTE)
        # each vehicle's coordinate along its route, re-read from its pose on its route's lane
        # (one that runs wide of a turn is behind the path length it drove)
        current = _segment(fixed["starts"], moving["s"])[..., None]
        lane = rest.gather(-1, current)[..., 0]
        on_lane, off_lane = lanes.local_coordinates(lane, x, y)
        start = fixed["starts"].expand_as(rest).gather(-1, current)[..., 0]
        s = start + torch.where(current[..., 0] > 0, on_lane.clamp(min=0), on_lane)
        # the ego on every lane once, then on each vehicle's route lanes
        coordinates = lanes.local_coordinates(
            self.every_lane, ego["x"][..., None], ego["y"][..., None]
        )
        flat = rest.flatten(-2)
        along, lateral = (c.gather(-1, flat).view_as(rest) for c in coordinates)
        ego_s = fixed["starts"] + along
        # the world's vehicles see the ego on their current lane, and on the next one of
        # their route once they are past the current one's end (their target lane then)
        segment = _segment(fixed["starts"], s)
        slots = self.slots
        next_starts = (
            fixed["starts"]
            .expand_as(rest)
            .gather(-1, (segment + 1).clamp(max=ROUTE - 1)[..., None])[..., 0]
        )
        switched = s > next_starts - LANE_LENGTH_MARGIN / 2
        seen = (slots == segment[..., None]) | (
            (slots == segment[..., None] + 1) & switched[..., None]
        )
        within = lanes.on_lane(fixed["rest"], along, lateral, NEIGHBOUR_MARGIN)
        on = seen & within & (ego_s >= s[..., None])
        ego_gap = torch.where(on, ego_s - s[..., None], torch.full_like(ego_s, math.inf)).amin(-1)
        desired = torch.where(moving["yielding"], 0.0, fixed["desired"])
        free = idm_free_acceleration(MODEL.delta, v, desired)
        accel, behind_ego = _follow(fixed, s, v, ego_gap, ego, heading, free)
        accel = self._stop_for_crosswalks(fixed, moving, segment, free, accel)
        wreck = fixed["wreck"]
        accel = torch.where(wreck, -v, accel)
        pose = self._drive(lane, on_lane, off_lane, (x, y, heading, v), accel, wreck, dt)
        moving["x"], moving["y"], moving["heading"], moving["speed"] = pose
        moving["s"] = s + v * dt
        moving["walk_along"] = self._walk(fixed, moving, ego, dt)
        moving["busy"] = self._busy_crosswalks(fixed, moving)
        # the ego's followers while it gives way on its side road are not its doing (the
        # worlds' eq. 8, as the invasive-action count)
        giving_way = route_index(self.ego_route, ego["lane"]) == 0  # the side road
        to_ego = moving["yielding"] & (moving["yield_to"] == 0)
        caused = (behind_ego | to_ego) & ~(behind_ego & giving_way[..., None])
        radius = self.p.interaction_radius
        return braking_sum(accel, caused, x, y, ego, fixed["present"], radius)

    def _drive(
        self,
        lane: Tensor,
        along: Tensor,
        lateral: Tensor,
        pose: tuple[Tensor, Tensor, Tensor, Tensor],
        accel: Tensor,
        wreck: Tensor,
        dt: float,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(x, y, heading, speed) `dt` later of vehicles at `pose`, (`along`, `lateral`) on their
        `lane`: the world's lane keeping (highway-env's ``steering_control``; a vehicle that
        takes a tight turn fast runs wide of it and converges back as the world's do) and its
        kinematic bicycle, in steps of at most ``STEERING_DT``; wrecks unsteered."""
        x, y, heading, v = pose
        steps = max(1, math.ceil(dt / STEERING_DT - 1e-9))
        for k in range(steps):
            if k:
                along, lateral = self.lanes.local_coordinates(lane, x, y)
            ahead = along + steering_speed(v) * MODEL.tau_pursuit
            heading_error = wrap_to_pi(heading - self.lanes.heading_at(lane, ahead))
            steering = torch.where(wreck, 0.0, lane_keeping_steering(lateral, heading_error, v))
            x, y, heading, v = bicycle_step(x, y, heading, v, steering, accel, dt / steps)
        return x, y, heading, v

    def _stop_for_crosswalks(
        self, fixed: Fields, moving: Fields, segment: Tensor, free: Tensor, accel: Tensor
    ) -> Tensor:
        """`accel` lowered, as the world's, for the stop line of the nearest busy crosswalk on
        each vehicle's current lane or the next ``CROSSWALK_LANES_AHEAD`` of its route (busy by
        the pedestrians as predicted)."""
        s, v = moving["s"], moving["speed"]
        distance = fixed["cw_stop"] - s[..., None]  # [..., M, C]
        ahead_of = fixed["cw_slot"] - segment[..., None]
        near = (ahead_of >= 0) & (ahead_of <= CROSSWALK_LANES_AHEAD)
        ahead, stopping = nearest_stop_line(distance, near & moving["busy"][..., None, :])
        brake = stop_line_acceleration(free, v, ahead)
        return torch.where(
            stopping, torch.minimum(accel, brake).clamp(-MODEL.acc_max, MODEL.acc_max), accel
        )

    def _busy_crosswalks(self, fixed: Fields, moving: Fields) -> Tensor:
        """Crosswalks ``[..., C]`` the vehicles stop for (``JunctionRoad``'s busy ones), by the
        pedestrians as predicted (kept as ``moving["busy"]``, which the search's ego reads)."""
        cw, along = fixed["cw"], moving["walk_along"]
        walking = (fixed["walk_speed"] > 0) & (along > 0) & (along < fixed["walk_length"])
        return occupied_crosswalks(
            cw,
            along,
            fixed["walk_forward"],
            walking,
            fixed["walk_from"],
            fixed["walk_to"],
            self.approach_margin,
            self.crosswalks,
        )

    def _walk(self, fixed: Fields, moving: Fields, ego: Fields, dt: float) -> Tensor:
        """The pedestrians' next coordinates along their crosswalks: on at their speed, unless
        the world's rule (``steps_blocked``) holds them beside the ego and the vehicles at their
        new poses."""
        along, sign = moving["walk_along"], fixed["walk_sign"]
        after = torch.minimum(
            (along + sign * fixed["walk_speed"] * dt).clamp(min=0), fixed["walk_length"]
        )
        px, py = self._crosswalk_point(fixed, after)
        entering = entering_carriageway(fixed["walk_from"], fixed["walk_to"], along, after)
        users = [_with_ego(ego[key], moving[key]) for key in ("x", "y", "heading", "speed")]
        qx, qy = self._crosswalk_point(fixed, along)
        blocked = steps_blocked(px, py, qx, qy, entering, *users, fixed["present_with_ego"])
        return torch.where(blocked, along, after)

    @staticmethod
    def _crosswalk_point(fixed: Fields, along: Tensor) -> tuple[Tensor, Tensor]:
        """(x, y) of the points `along` the pedestrians' crosswalks."""
        return (
            fixed["walk_x0"] + along * fixed["walk_ux"],
            fixed["walk_y0"] + along * fixed["walk_uy"],
        )

    def poses(self, fixed: Fields, moving: Fields) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(x, y, heading, speed) ``[..., M + P]`` of the vehicles, then the pedestrians."""
        x, y, heading = moving["x"], moving["y"], moving["heading"]
        along = moving["walk_along"]
        wx, wy = self._crosswalk_point(fixed, along)
        walk_v = torch.where(along == fixed["walk_end"], 0.0, fixed["walk_speed"])
        walkers = (wx, wy, fixed["walk_heading"], walk_v)
        vehicles = (x, y, heading, moving["speed"])
        return tuple(  # type: ignore[return-value]
            torch.cat([v, w.expand(*v.shape[:-1], w.shape[-1])], -1)
            for v, w in zip(vehicles, walkers, strict=True)
        )

    def contact_poses(self, fixed: Fields, moving: Fields) -> tuple[Tensor, Tensor, Tensor]:
        """(x, y, heading) ``[..., M + P + M]`` of what the ego must not touch: the vehicles,
        the pedestrians, then the vehicles' ghosts (where each would be had it taken the other
        route from its lane; present where ``fixed["ghost"]``)."""
        x, y, heading, _ = self.poses(fixed, moving)
        ghosts = self._vehicle_pose(fixed, moving["s"], route="turn")
        return tuple(  # type: ignore[return-value]
            torch.cat([a, g], -1) for a, g in zip((x, y, heading), ghosts, strict=True)
        )

    @staticmethod
    def contact_boxes(
        fixed: Fields, present: Tensor, length: Tensor, width: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(present, length, width) ``[..., M + P + M]`` of the road users of
        :meth:`contact_poses` from those of the vehicles and pedestrians ``[..., M + P]``."""
        ghost = fixed["ghost"]
        vehicles = ghost.shape[-1]
        return (
            torch.cat([present, ghost], -1),
            torch.cat([length, length[..., :vehicles]], -1),
            torch.cat([width, width[..., :vehicles]], -1),
        )

    def _vehicle_pose(
        self, fixed: Fields, s: Tensor, route: str = "rest"
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Poses of the vehicles at coordinates `s` ``[..., M]`` or ``[..., M, T]`` along their
        `route` (``rest``, or the ghosts' ``turn``)."""
        ids = fixed["route_id" if route == "rest" else "turn_id"]
        return self.routes.pose(ids.reshape(*ids.shape, *[1] * (s.dim() - ids.dim())), s)

    def _ego_on_route(self, ego: Fields) -> tuple[Tensor, Tensor]:
        """The ego's coordinate along its route and its lane there."""
        lane = ego["lane"]
        k = route_index(self.ego_route, lane)
        along, _ = self.lanes.local_coordinates(lane, ego["x"], ego["y"])
        return self.ego_starts[k] + along, lane


def _with_ego(ego: Tensor, others: Tensor) -> Tensor:
    """Road users' values ``[..., 1 + M]``: the ego's ``[...]`` in column 0, then the others'
    (broadcast to the ego's shape)."""
    return torch.cat([ego[..., None], others.expand(*ego.shape, others.shape[-1])], -1)


def _segment(starts: Tensor, s: Tensor) -> Tensor:
    """Which lane of a route each coordinate `s` is on (lane by lane: a sum over a last
    dimension of ROUTE - 1 is several times slower)."""
    segment = (s >= starts[..., 1]).long()
    for k in range(2, ROUTE):
        segment += s >= starts[..., k]
    return segment


__all__ = ["PREDICTION_TIMES", "HighwayReaction", "IntersectionReaction", "braking_sum"]
