"""T(s, a) at the T-intersection (:class:`bida.envs.world.intersection.IntersectionWorld`)."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.world.base import EgoTask
from bida.envs.world.intersection import (
    FASTER,
    IDLE,
    SLOWER,
    IntersectionWorld,
    route_task,
)
from bida.envs.world.lanes import ROUTE, route_index
from bida.envs.world.models import (
    MODEL,
    lane_keeping_steering,
    steering_speed,
    stop_line_acceleration,
    wrap_to_pi,
)
from bida.envs.world.pedestrians import nearest_stop_line, occupied_crosswalks
from bida.search.models.constant_velocity import ConstantVelocityModel, Fields


class IntersectionModel(ConstantVelocityModel):
    """Longitudinal meta-actions (SLOWER / IDLE / FASTER); the ego drives the world's
    ``IntersectionWorld.ego_route`` with its route following (past the end of its target lane,
    the route's next lane) and pure-pursuit lane keeping on the curved lanes; its lane is the
    world's closest lane by position and heading. Off-road: off that lane; task: ``exit_distance``
    into the route's last lane (the world's tests). Context: the vehicles (absent ones masked)
    and the pedestrians, who also keep their velocity (a waiting one stands); ego state: the
    common fields and the target lane. With ``ego_crosswalk_stops`` the ego's speed controller
    brakes for the stop line of the nearest busy crosswalk ahead on its route, as the world's
    (busy by the pedestrians as the model predicts them)."""

    n_actions = 3
    faster, slower, idle = FASTER, SLOWER, IDLE

    def __init__(self, world: IntersectionWorld, dt: float) -> None:
        super().__init__(world, dt)
        self.lanes, route = world.lanes, world.ego_route
        self.route = route
        self.next_lane = torch.arange(self.lanes.count, device=self.device)
        self.next_lane[route[:-1]] = route[1:]
        self.crosswalk_stops = world.p.ego_crosswalk_stops
        length = self.lanes.length[route]
        self.route_starts = torch.cat([torch.zeros_like(length[:1]), length[:-1].cumsum(0)])
        self.route_stop_lines = self.route_starts[:, None] + world.stops[route]  # [ROUTE, C]
        self.cw_from, self.cw_to = world.cw_from, world.cw_to
        self.crosswalks = len(world.crosswalks)
        self.approach_margin = world.p.pedestrian_approach_margin

    def _others(self, state: TensorDict) -> Fields:
        vehicles = self._vehicle_columns(state)
        walkers = {key: state[f"walk_{key}"] for key in ("x", "y", "heading")}
        one = torch.ones_like(walkers["x"])
        walkers.update(
            speed=state["walk_v"],
            present=torch.ones_like(walkers["x"], dtype=torch.bool),
            length=one * Pedestrian.LENGTH,
            width=one * Pedestrian.WIDTH,
            pedestrian=one,
        )
        return {key: torch.cat([vehicles[key], walkers[key]], 1) for key in vehicles}

    def _context(self, state: TensorDict) -> Fields:
        if not self.crosswalk_stops:
            return {}
        keys = ("crosswalk", "along", "forward", "v")
        return {f"walk_{key}": state[f"walk_{key}"] for key in keys}

    def _ego(self, state: TensorDict) -> Fields:
        return {"target_lane": state["target_lane"][:, 0]}

    def _controls(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor]:
        steering, accel = super()._controls(context, ego)
        if self.crosswalk_stops:
            distance, stopping = self._crosswalk_stop(context, ego)
            free = accel.clamp(max=self.p.ego_accel_limits[1])
            brake = stop_line_acceleration(free, ego["speed"], distance)
            accel = torch.where(stopping, torch.minimum(accel, brake), accel)
        return steering, accel

    def _crosswalk_stop(self, context: Fields, ego: Fields) -> tuple[Tensor, Tensor]:
        """(distance [m] from the ego's centre to the stop line of the nearest busy crosswalk
        on the rest of its route, whether there is one) ``[B, W]``, as the world's."""
        lane = ego["target_lane"]
        k = route_index(self.route, lane)
        along, _ = self.lanes.local_coordinates(lane, ego["x"], ego["y"])
        distance = self.route_stop_lines - (self.route_starts[k] + along)[..., None, None]
        ahead = torch.arange(ROUTE, device=self.device) >= k[..., None]
        counts = ahead[..., None] & self._busy_crosswalks(context, ego)[..., None, :]
        return nearest_stop_line(distance.flatten(-2), counts.flatten(-2))

    def _busy_crosswalks(self, context: Fields, ego: Fields) -> Tensor:
        """Crosswalks ``[B, W, C]`` with a pedestrian on the carriageway or walking up to it at
        the state's time, the pedestrians at constant velocity from the root."""
        cw, forward, v = (context[f"walk_{key}"][:, None] for key in ("crosswalk", "forward", "v"))
        sign = torch.where(forward, 1.0, -1.0).to(v.dtype)
        along = context["walk_along"][:, None] + sign * v * ego["time"][..., None]
        return occupied_crosswalks(
            cw,
            along,
            forward,
            v != 0,
            self.cw_from[cw],
            self.cw_to[cw],
            self.approach_margin,
            self.crosswalks,
        )

    def _steering(self, context: Fields, ego: Fields) -> Tensor:
        """Route following (past the end of the target lane, the route's next lane), then
        pure-pursuit lane keeping on the target lane."""
        lanes, target = self.lanes, ego["target_lane"]
        both = torch.stack([target, self.next_lane[target]])
        along, lateral = lanes.local_coordinates(both, ego["x"], ego["y"])
        after = lanes.after_end(target, along[0])
        ego["target_lane"], along, lateral = (
            torch.where(after, v[1], v[0]) for v in (both, along, lateral)
        )
        ahead = along + steering_speed(ego["speed"]) * MODEL.tau_pursuit
        heading_error = wrap_to_pi(ego["heading"] - lanes.heading_at(ego["target_lane"], ahead))
        return lane_keeping_steering(lateral, heading_error, ego["speed"])

    def _task(self, context: Fields, pose: Fields) -> EgoTask:
        lane = self.lanes.closest(pose["x"], pose["y"], pose["heading"])
        return route_task(
            self.p, self.lanes, self.route, lane, pose["x"], pose["y"], pose["heading"]
        )
