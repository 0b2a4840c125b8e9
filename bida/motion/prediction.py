"""What the lattice planner expects the other road users to do while the ego follows a candidate.

``motion.prediction=cv``: everyone keeps their velocity, whatever the ego does (the paper's
planner). ``motion.prediction=interactive``: the envs layer's reactive prediction
(:class:`~bida.envs.world.forecast.Forecast`, the one the search uses), rolled beside every
candidate at once: a follower brakes for the ego that cuts in, a turning vehicle turns, a
priority vehicle yields or not by the T's rule, a pedestrian crosses. It steps every
``forecast_dt`` and is interpolated to the planner's time grid.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch

from bida.envs.world.forecast import Forecast

Poses = tuple[np.ndarray, np.ndarray, np.ndarray]


class Prediction(Protocol):
    """Poses (x, y, heading) ``[C or 1, M, K]`` of the road users at the planner's times beside
    ego trajectories (x, y, heading, speed) ``[C, K]``; `reacts`: whether they depend on them."""

    reacts: bool

    def __call__(self, x: np.ndarray, y: np.ndarray, heading: np.ndarray, v: np.ndarray) -> Poses:
        """The road users' poses beside each ego trajectory."""
        ...


class ConstantVelocity:
    """Every road user keeps its speed and heading (the ego is not looked at)."""

    reacts = False

    def __init__(self, x, y, heading, speed, times: np.ndarray) -> None:
        vx, vy = speed * np.cos(heading), speed * np.sin(heading)
        self.poses = (
            (x[:, None] + vx[:, None] * times)[None],
            (y[:, None] + vy[:, None] * times)[None],
            np.broadcast_to(heading[:, None], (len(x), len(times)))[None],
        )

    def __call__(self, x, y, heading, v) -> Poses:
        return self.poses


class Reactive:
    """The forecast's road users (its `present` columns) beside each candidate, stepped every
    `dt` and linearly interpolated to `times` (heading unwrapped)."""

    reacts = True

    def __init__(self, forecast: Forecast, times: np.ndarray, dt: float) -> None:
        self.forecast, self.times, self.dt = forecast, times, dt
        self.coarse = np.arange(int(np.ceil(times[-1] / dt - 1e-9)) + 1) * dt
        self.keep = forecast.present.numpy()

    def __call__(self, x, y, heading, v) -> Poses:
        ego = [
            torch.from_numpy(_interp_last(self.coarse, self.times, a))
            for a in (x, y, np.unwrap(heading, axis=-1), v)
        ]
        motion = self.forecast.roll(*ego, self.dt)
        coarse = [a.numpy()[:, self.keep] for a in (motion.x, motion.y, motion.heading)]
        coarse[2] = np.unwrap(coarse[2], axis=-1)
        return tuple(_interp_last(self.times, self.coarse, a) for a in coarse)  # type: ignore[return-value]


def _interp_last(t: np.ndarray, grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    """`values` ``[..., len(grid)]`` linearly interpolated at `t` along the last axis."""
    k = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 2)
    w = (t - grid[k]) / (grid[k + 1] - grid[k])
    return values[..., k] * (1 - w) + values[..., k + 1] * w
