"""T(s, a) on the highway (:class:`bida.envs.world.highway.HighwayWorld` scenes)."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.world.base import EgoTask
from bida.envs.world.highway import (
    FASTER,
    IDLE,
    LANE_LEFT,
    LANE_RIGHT,
    SLOWER,
    HighwayWorld,
    highway_task,
)
from bida.envs.world.models import (
    lane_keeping_steering,
    new_follower_acceleration,
    wrap_to_pi,
)
from bida.search.models.constant_velocity import ConstantVelocityModel, Fields


class HighwayModel(ConstantVelocityModel):
    """The five meta-actions; the ego keeps its target lane with the world's lane-keeping
    steering; off-road, task completion and task features are the world's functions. Context:
    the vehicles and the task lane; ego state: the common fields and the target lane.

    With a `lane_change_braking` b_safe [m/s^2], a lane change is legal only where MOBIL's
    safety criterion admits it on the model's prediction of the others at the node: its new
    follower would brake no harder than b_safe behind the ego (the rule driver's and the
    world's own vehicles' test)."""

    n_actions = 5
    faster, slower, idle = FASTER, SLOWER, IDLE

    def __init__(
        self, world: HighwayWorld, dt: float, lane_change_braking: float | None = None
    ) -> None:
        super().__init__(world, dt)
        self.lane_change_braking = lane_change_braking

    def legal(self, context: TensorDict, state: TensorDict) -> Tensor:
        legal = super().legal(context, state)
        if self.lane_change_braking is None:
            return legal
        context_fields, ego = dict(context.items()), dict(state.items())
        others = self._others_now(context_fields, ego)
        present = context_fields["present"][:, None]
        pose = (ego["x"], ego["heading"], ego["speed"])
        for action, side in ((LANE_LEFT, -1), (LANE_RIGHT, 1)):
            lane_y = (ego["target_lane"] + side) * self.p.lane_width
            accel = new_follower_acceleration(others, present, pose, lane_y, self.p.lane_width / 2)
            legal[..., action] &= accel >= -self.lane_change_braking
        return legal

    def _context(self, state: TensorDict) -> Fields:
        return {"task_lane": state["task_lane"]}

    def _ego(self, state: TensorDict) -> Fields:
        return {"target_lane": state["target_lane"][:, 0]}

    def _meta_action(self, ego: Fields, action: Tensor) -> None:
        lane = ego["target_lane"]
        lane = torch.where(action == LANE_LEFT, (lane - 1).clamp(min=0), lane)
        ego["target_lane"] = torch.where(
            action == LANE_RIGHT, (lane + 1).clamp(max=self.p.lanes - 1), lane
        )

    def _steering(self, context: Fields, ego: Fields) -> Tensor:
        lateral = ego["y"] - ego["target_lane"] * self.p.lane_width
        return lane_keeping_steering(lateral, wrap_to_pi(ego["heading"]), ego["speed"])

    def _task(self, context: Fields, pose: Fields) -> EgoTask:
        p, y = self.p, pose["y"]
        lane = torch.round(y / p.lane_width).clamp(0, p.lanes - 1).long()
        return highway_task(p, lane, y, pose["heading"], context["task_lane"][:, None])
