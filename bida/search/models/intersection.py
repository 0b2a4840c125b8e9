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
from bida.envs.world.models import MODEL, lane_keeping_steering, steering_speed, wrap_to_pi
from bida.search.models.constant_velocity import ConstantVelocityModel, Fields


class IntersectionModel(ConstantVelocityModel):
    """Longitudinal meta-actions (SLOWER / IDLE / FASTER); the ego drives the world's
    ``IntersectionWorld.ego_route`` with its route following (past the end of its target lane,
    the route's next lane) and pure-pursuit lane keeping on the curved lanes; its lane is the
    world's closest lane by position and heading. Off-road: off that lane; task: ``exit_distance``
    into the route's last lane (the world's tests). Context: the vehicles (absent ones masked)
    and the pedestrians, who also keep their velocity (a waiting one stands); ego state: the
    common fields and the target lane."""

    n_actions = 3
    faster, slower, idle = FASTER, SLOWER, IDLE

    def __init__(self, world: IntersectionWorld, dt: float) -> None:
        super().__init__(world, dt)
        self.lanes, route = world.lanes, world.ego_route
        self.route = route
        self.next_lane = torch.arange(self.lanes.count, device=self.device)
        self.next_lane[route[:-1]] = route[1:]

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

    def _ego(self, state: TensorDict) -> Fields:
        return {"target_lane": state["target_lane"][:, 0]}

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
