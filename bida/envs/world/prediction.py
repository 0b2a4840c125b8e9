"""Constant-velocity prediction of road users: the transition model the search builds on
(paper eq. 13: surrounding vehicles and pedestrians keep their current speed and heading)."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def constant_velocity_rollout(state: TensorDict, horizon: float, dt: float) -> TensorDict:
    """Future ``x`` / ``y`` ``[..., N, T]`` of every road user at ``dt, 2 dt, ..., horizon``
    seconds, from a state with ``x``, ``y``, ``heading``, ``speed`` of shape ``[..., N]``."""
    steps = int(round(horizon / dt))
    t = torch.arange(1, steps + 1, dtype=state["x"].dtype, device=state["x"].device) * dt
    vx = (state["speed"] * torch.cos(state["heading"]))[..., None]
    vy = (state["speed"] * torch.sin(state["heading"]))[..., None]
    return TensorDict(
        {
            "x": state["x"][..., None] + vx * t,
            "y": state["y"][..., None] + vy * t,
            "t": t.expand_as(vx * t),
        },
        batch_size=state.batch_size,
    )
