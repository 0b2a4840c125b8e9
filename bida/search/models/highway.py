"""T(s, a) on the highway (:class:`bida.envs.world.highway.HighwayWorld` scenes)."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.world.highway import FASTER, LANE_LEFT, LANE_RIGHT, SLOWER
from bida.envs.world.models import MODEL, lane_keeping_steering, wrap_to_pi
from bida.search.models.constant_velocity import ConstantVelocityModel, Fields


class HighwayModel(ConstantVelocityModel):
    """The five meta-actions; the ego keeps its target lane with the world's lane-keeping
        steering; off-road: a corner of its box beyond the carriageway (the box's reach across the
    road); task: settled in the task
        lane (the world's tests). Context: the vehicles and the task lane; ego state: the common
        fields and the target lane."""

    n_actions = 5
    faster, slower = FASTER, SLOWER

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

    def _watch(self, context: Fields, pose: Fields) -> tuple[Tensor, Tensor]:
        p, w = self.p, self.p.lane_width
        h = pose["heading"]
        reach = MODEL.length / 2 * torch.sin(h).abs() + MODEL.width / 2 * torch.cos(h).abs()
        offroad = (pose["y"] - reach < -w / 2) | (pose["y"] + reach > (p.lanes - 0.5) * w)
        task_lane = context["task_lane"][:, None]
        lane = torch.round(pose["y"] / w).clamp(0, p.lanes - 1).long()
        complete = (
            (lane == task_lane)
            & ((pose["y"] - task_lane * w).abs() <= p.settle_lateral)
            & (wrap_to_pi(pose["heading"]).abs() <= p.settle_heading)
        )
        return offroad, complete

    def _task_features(self, context: Fields, pose: Fields) -> tuple[Tensor, Tensor]:
        p, w = self.p, self.p.lane_width
        width, y = p.lanes * w, pose["y"]
        centre = (p.lanes - 1) * w / 2
        to_task = (context["task_lane"][:, None] * w - y) / width
        task = torch.stack([to_task, (y - centre) / (width / 2)], -1)
        return task, wrap_to_pi(pose["heading"])
