"""Constant-velocity prediction of road users: the transition model the search builds on
(paper eq. 13: surrounding vehicles and pedestrians keep their current speed and heading)."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torch import Tensor


def velocity(heading: Tensor, speed: Tensor) -> tuple[Tensor, Tensor]:
    """(vx, vy) of road users moving at `speed` along `heading`."""
    return speed * torch.cos(heading), speed * torch.sin(heading)


def constant_velocity_positions(
    x: Tensor, y: Tensor, vx: Tensor, vy: Tensor, t: Tensor
) -> tuple[Tensor, Tensor]:
    """Where road users at (x, y) with velocity (vx, vy) are `t` seconds later (broadcast)."""
    return x + vx * t, y + vy * t


def constant_velocity_rollout(state: TensorDict, horizon: float, dt: float) -> TensorDict:
    """Future ``x`` / ``y`` ``[..., N, T]`` of every road user at ``dt, 2 dt, ..., horizon``
    seconds, from a state with ``x``, ``y``, ``heading``, ``speed`` of shape ``[..., N]``."""
    steps = int(round(horizon / dt))
    t = torch.arange(1, steps + 1, dtype=state["x"].dtype, device=state["x"].device) * dt
    vx, vy = velocity(state["heading"], state["speed"])
    x, y = constant_velocity_positions(
        state["x"][..., None], state["y"][..., None], vx[..., None], vy[..., None], t
    )
    return TensorDict({"x": x, "y": y, "t": t.expand_as(x)}, batch_size=state.batch_size)
