"""Constant-velocity prediction of road users: the transition model the search builds on
(paper eq. 13: surrounding vehicles and pedestrians keep their current speed and heading)."""

from __future__ import annotations

import torch
from torch import Tensor


def velocity(heading: Tensor, speed: Tensor) -> tuple[Tensor, Tensor]:
    """(vx, vy) of road users moving at `speed` along `heading`."""
    return speed * torch.cos(heading), speed * torch.sin(heading)


def constant_velocity_positions(
    x: Tensor, y: Tensor, vx: Tensor, vy: Tensor, t: Tensor
) -> tuple[Tensor, Tensor]:
    """Where road users at (x, y) with velocity (vx, vy) are `t` seconds later (broadcast)."""
    return x + vx * t, y + vy * t
