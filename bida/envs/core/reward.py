"""The paper's reward (eq. 3-8): one implementation for the envs, the batched world and the search.

Every function works on torch tensors of any batch shape, so a highway-env scene (scalars) and
a batch of torch worlds compute the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from bida.errors import require

TERMS = ("success", "safety", "comfort", "efficiency", "interaction")


@dataclass
class RewardConfig:
    """Weights of eq. 3, R = sum_k w_k R_k, and the constants of eq. 4-8 (the constants are the
    paper's; the weights are ours, the paper gives none)."""

    success: float = 1.0
    """w_success, the weight of the success term (eq. 4)"""
    safety: float = 0.2
    """w_safety, the weight of the safety term (eq. 5)"""
    comfort: float = 0.05
    """w_comfort, the weight of the comfort term (eq. 7)"""
    efficiency: float = 0.1
    """w_efficiency, the weight of the efficiency term (eq. 6)"""
    interaction: float = 0.05
    """w_interaction, the weight of the interaction term (eq. 8)"""
    collision_value: float = -10.0
    """eq. 4, collision"""
    completion_value: float = 10.0
    """eq. 4, task complete"""
    no_feasible_plan_value: float = -5.0
    """eq. 4, the planner found no feasible trajectory"""
    safety_distance_scale: float = 0.2
    """eq. 5: -1 / (1 + 0.2 d_min^2)"""
    comfort_accel_scale: float = 0.5
    """eq. 7: -0.5 |delta a_x|"""
    comfort_steering_scale: float = 0.2
    """eq. 7: -0.2 |delta steering|"""

    def __post_init__(self) -> None:
        for term in TERMS:
            require(
                getattr(self, term) >= 0, term, f"weight must be >= 0, got {getattr(self, term)}"
            )
        require(self.safety_distance_scale > 0, "safety_distance_scale", "must be > 0")


def reward_terms(
    cfg: RewardConfig,
    *,
    collided: Tensor,
    completed: Tensor,
    no_feasible_plan: Tensor,
    min_distance: Tensor,
    offroad: Tensor,
    speed: Tensor,
    target_speed: Tensor | float,
    delta_accel: Tensor,
    delta_steering: Tensor,
    interaction_accel: Tensor,
) -> dict[str, Tensor]:
    """The five normalised terms of eq. 4-8, each of the inputs' batch shape.

    `interaction_accel` is the sum of the negative accelerations of the road users the ego
    affects (eq. 8: vehicles yielding to it and its followers, not those behind an ego that
    gives way on its approach to the T's junction); `delta_accel` / `delta_steering` are the
    changes of the ego's longitudinal acceleration and steering angle since the previous
    decision (eq. 7).
    """
    zero = torch.zeros_like(min_distance)
    success = torch.where(
        collided,
        zero + cfg.collision_value,
        torch.where(
            completed,
            zero + cfg.completion_value,
            torch.where(no_feasible_plan, zero + cfg.no_feasible_plan_value, zero),
        ),
    )
    safety = -1.0 / (1.0 + cfg.safety_distance_scale * min_distance**2) - offroad.to(zero.dtype)
    comfort = -cfg.comfort_accel_scale * delta_accel.abs() - cfg.comfort_steering_scale * (
        delta_steering.abs()
    )
    efficiency = (speed / target_speed).clamp(0.0, 1.0)
    interaction = interaction_accel.clamp(max=0.0)
    return {
        "success": success,
        "safety": safety,
        "comfort": comfort,
        "efficiency": efficiency,
        "interaction": interaction,
    }


def total_reward(cfg: RewardConfig, terms: dict[str, Tensor]) -> Tensor:
    """Eq. 3: the weighted sum of the terms."""
    return sum(getattr(cfg, name) * terms[name] for name in TERMS)
