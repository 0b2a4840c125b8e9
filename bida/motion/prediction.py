"""What the lattice planner expects the other road users to do while the ego follows a candidate.

``motion.prediction=cv``: everyone keeps their velocity, whatever the ego does (the paper's
planner). ``motion.prediction=interactive``: the envs layer's reactive prediction
(:class:`~bida.envs.world.forecast.Forecast`, the one the search uses), rolled beside every
candidate at once: a follower brakes for the ego that cuts in, a turning vehicle turns, a
priority vehicle yields or not by the T's rule, a pedestrian crosses. It steps every
``forecast_dt`` and is interpolated to the planner's time grid.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Sequence
from typing import NamedTuple, Protocol, TypeVar

import numpy as np
import torch

from bida.envs.world.forecast import Forecast, Motion, roll_together
from bida.envs.world.models import wrap_to_pi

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
        self.keep = forecast.present
        self._to_coarse = _Interpolation(self.coarse, times)
        self._to_times = _Interpolation(times, self.coarse)

    def __call__(self, x, y, heading, v) -> Poses:
        return answer_together([Request(self, x, y, heading, v)])[0]

    def ego(self, x, y, heading, v) -> tuple[torch.Tensor, ...]:
        """Ego trajectories ``[C, K]`` at the planner's times, at the forecast's steps."""
        fine = [torch.from_numpy(a) for a in (x, y, heading, v)]
        fine[2] = _unwrap(fine[2])
        return tuple(self._to_coarse(a) for a in fine)

    def poses(self, motion: Motion) -> Poses:
        """The forecast's `motion` of the road users at the planner's times."""
        coarse = [a[:, self.keep] for a in (motion.x, motion.y, motion.heading)]
        coarse[2] = _unwrap(coarse[2])
        return tuple(self._to_times(a).numpy() for a in coarse)  # type: ignore[return-value]


class Request(NamedTuple):
    """What a planner asks its prediction: the road users beside ego trajectories ``[C, K]``."""

    prediction: Prediction
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    v: np.ndarray

    @property
    def trajectories(self) -> tuple[np.ndarray, ...]:
        return self.x, self.y, self.heading, self.v


R = TypeVar("R")
Asking = Generator[Request, Poses, R]
"""A computation that asks its predictions through requests (the planner's planning)."""


def answered(asking: Asking[R]) -> R:
    """The result of `asking`, each of its requests answered on the spot."""
    try:
        request = next(asking)
        while True:
            request = asking.send(request.prediction(*request.trajectories))
    except StopIteration as done:
        return done.value


def answered_together(askings: Sequence[Asking[R]]) -> list[R]:
    """The results of `askings`, run in step: the requests of each round answered together
    (:func:`answer_together`)."""
    results: list[R | None] = [None] * len(askings)
    requests: dict[int, Request] = {}

    def advance(i: int, answer: Poses | None) -> None:
        try:
            requests[i] = next(askings[i]) if answer is None else askings[i].send(answer)
        except StopIteration as done:
            results[i] = done.value

    for i in range(len(askings)):
        advance(i, None)
    while requests:
        waiting = list(requests.items())
        requests.clear()
        for (i, _), answer in zip(waiting, answer_together([r for _, r in waiting]), strict=True):
            advance(i, answer)
    return results  # type: ignore[return-value]


def answer_together(requests: Sequence[Request]) -> list[Poses]:
    """The answers to `requests`, the reactive ones of one world's scenes rolled as one batch
    (:func:`~bida.envs.world.forecast.roll_together`), the others one by one."""
    answers: list[Poses | None] = [None] * len(requests)
    groups: dict[tuple, list[int]] = {}
    for i, request in enumerate(requests):
        p = request.prediction
        if isinstance(p, Reactive):
            key = (id(p.forecast.reaction), p.dt, p.coarse.tobytes(), p.times.tobytes())
            groups.setdefault(key, []).append(i)
        else:
            answers[i] = p(*request.trajectories)
    for members in groups.values():
        predictions = [requests[i].prediction for i in members]
        egos = [p.ego(*requests[i].trajectories) for p, i in zip(predictions, members, strict=True)]
        forecasts = [p.forecast for p in predictions]
        motions = roll_together(forecasts, egos, predictions[0].dt)
        for i, p, motion in zip(members, predictions, motions, strict=True):
            answers[i] = p.poses(motion)
    return answers  # type: ignore[return-value]


class _Interpolation:
    """Linear interpolation along the last axis from the time grid `grid` to the times `t`."""

    def __init__(self, t: np.ndarray, grid: np.ndarray) -> None:
        k = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, len(grid) - 2)
        self.weight = torch.from_numpy((t - grid[k]) / (grid[k + 1] - grid[k]))
        self.before, self.after = torch.from_numpy(k), torch.from_numpy(k + 1)

    def __call__(self, values: torch.Tensor) -> torch.Tensor:
        """`values` ``[..., len(grid)]`` at the times ``[..., len(t)]`` (float64)."""
        values = values.to(self.weight.dtype)
        return torch.lerp(values[..., self.before], values[..., self.after], self.weight)


def _unwrap(angle: torch.Tensor) -> torch.Tensor:
    """`angle` along the last axis without its jumps of more than pi (``np.unwrap``'s rule)."""
    step = torch.diff(angle, dim=-1)
    wrapped = wrap_to_pi(step)
    wrapped = torch.where((wrapped == -math.pi) & (step > 0), math.pi, wrapped)
    correction = torch.where(step.abs() < math.pi, 0.0, wrapped - step)
    return torch.cat([angle[..., :1], angle[..., 1:] + correction.cumsum(-1)], -1)
