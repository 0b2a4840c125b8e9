"""The partially observable kinematic view every agent gets (both scenarios, both backends).

Shape ``[K + 1, 8]``, one row per road user, columns :data:`FEATURES`:

* row 0 is the ego: ``presence=1``, then two task features (``x``, ``y`` columns: see each
  scenario), its velocity in the frame of its lane / path divided by the speed scale, and its
  heading relative to that lane / path;
* rows 1..K are the K nearest other road users (vehicles and pedestrians) within the sensing
  range, nearest first: position and velocity relative to the ego, in the ego's frame, divided by
  the sensing range and the speed scale; heading relative to the ego; ``pedestrian`` 1 or 0.
  Missing rows are all zero (``presence=0``).

Every entry has the range :func:`observation_bounds` gives, what both backends declare (the
gymnasium ``Box``, the TorchRL ``Bounded`` spec) and what :func:`scenario_observation` clips to.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import torch
from torch import Tensor

from bida.envs.core.vehicle import MODEL

if TYPE_CHECKING:
    from bida.envs.core.config import ScenarioConfig

FEATURES = ("presence", "x", "y", "vx", "vy", "cos_h", "sin_h", "pedestrian")


def observation_bounds(p: ScenarioConfig) -> tuple[Tensor, Tensor]:
    """(low, high), each ``[K + 1, 8]`` float64, of the observation under scenario config `p`:

    * presence and pedestrian in [0, 1]; cos_h and sin_h in [-1, 1];
    * the others' x and y in [-1, 1]: they are observed within the sensing range;
    * the ego's task features within ``p.task_feature_bound`` (see each scenario's config);
    * velocities: no road user is faster than ``max(MODEL.max_speed, p.speed_limit)`` (highway-env
      lets no vehicle accelerate past its ``MAX_SPEED``, and none starts above the speed limit),
      so the ego's components are within that over the speed scale and the others' (relative to
      the ego) within twice that.

    Only rare states exceed them (a speed overshooting ``MAX_SPEED`` within a simulation step,
    the ego's centre past the road edge at the step it leaves the road), and
    :func:`scenario_observation` clips those into them.
    """
    return tuple(bound.clone() for bound in _shared_bounds(p, torch.float64, "cpu"))


def _shared_bounds(
    p: ScenarioConfig, dtype: torch.dtype, device: torch.device | str
) -> tuple[Tensor, Tensor]:
    speed = max(MODEL.max_speed, p.speed_limit) / p.speed_limit
    return _bounds(p.observed_objects, p.task_feature_bound, speed, dtype, device)


@functools.lru_cache(maxsize=64)
def _bounds(
    count: int, task: float, speed: float, dtype: torch.dtype, device: torch.device | str
) -> tuple[Tensor, Tensor]:
    """The bounds, built once per scenario, dtype and device (read-only: shared by callers)."""
    high = torch.ones(count + 1, len(FEATURES), dtype=dtype, device=device)
    high[0, 1:3] = task
    high[0, 3:5] = speed
    high[1:, 3:5] = 2 * speed
    low = -high
    low[:, FEATURES.index("presence")] = 0.0
    low[:, FEATURES.index("pedestrian")] = 0.0
    return low, high


def ego_row(task: Tensor, speed: Tensor, relative_heading: Tensor, speed_scale: float) -> Tensor:
    """Row 0: the ego in the frame of its lane / path, with two task features `task` [..., 2]."""
    v = speed / speed_scale
    return torch.stack(
        [
            torch.ones_like(v),
            task[..., 0],
            task[..., 1],
            v * torch.cos(relative_heading),
            v * torch.sin(relative_heading),
            torch.cos(relative_heading),
            torch.sin(relative_heading),
            torch.zeros_like(v),
        ],
        dim=-1,
    )


def kinematic_observation(
    ego: Tensor,
    others: Tensor,
    present: Tensor,
    ego_features: Tensor,
    *,
    sensing_range: float,
    count: int,
    speed_scale: float,
) -> Tensor:
    """Observation ``[..., count + 1, 8]`` from the ego ``[..., 4]`` (x, y, heading, speed) and
    the others ``[..., N, 5]`` (x, y, heading, speed, is_pedestrian), mask `present` ``[..., N]``.
    """
    heading = ego[..., 2:3]
    cos, sin = torch.cos(heading), torch.sin(heading)
    dx = others[..., 0] - ego[..., 0:1]
    dy = others[..., 1] - ego[..., 1:2]
    distance = torch.hypot(dx, dy)
    visible = present & (distance <= sensing_range)
    ego_vx = ego[..., 3:4] * cos
    ego_vy = ego[..., 3:4] * sin
    vx = others[..., 3] * torch.cos(others[..., 2]) - ego_vx
    vy = others[..., 3] * torch.sin(others[..., 2]) - ego_vy
    rel_heading = others[..., 2] - heading
    rows = torch.stack(
        [
            visible.to(others.dtype),
            (dx * cos + dy * sin) / sensing_range,
            (-dx * sin + dy * cos) / sensing_range,
            (vx * cos + vy * sin) / speed_scale,
            (-vx * sin + vy * cos) / speed_scale,
            torch.cos(rel_heading),
            torch.sin(rel_heading),
            others[..., 4],
        ],
        dim=-1,
    )
    rows = rows * visible.unsqueeze(-1)
    n = others.shape[-2]
    if n < count:
        pad = rows.new_zeros(*rows.shape[:-2], count - n, rows.shape[-1])
        rows = torch.cat([rows, pad], dim=-2)
        distance = torch.cat([distance, distance.new_full(pad.shape[:-1], float("inf"))], -1)
        visible = torch.cat([visible, visible.new_zeros(pad.shape[:-1])], -1)
    key = torch.where(visible, distance, torch.full_like(distance, float("inf")))
    nearest = key.topk(count, dim=-1, largest=False, sorted=True).indices
    chosen = rows.gather(-2, nearest.unsqueeze(-1).expand(*nearest.shape, rows.shape[-1]))
    return torch.cat([ego_features.unsqueeze(-2), chosen], dim=-2)


def scenario_observation(
    p, ego: Tensor, others: Tensor, present: Tensor, task: Tensor, relative_heading: Tensor
) -> Tensor:
    """The observation under a scenario config `p` (its sensing range, ``observed_objects`` and
    speed limit as the speed scale), clipped to :func:`observation_bounds`; `task` and
    `relative_heading` make the ego's row."""
    row = ego_row(task, ego[..., 3], relative_heading, p.speed_limit)
    obs = kinematic_observation(
        ego,
        others,
        present,
        row,
        sensing_range=p.sensing_range,
        count=p.observed_objects,
        speed_scale=p.speed_limit,
    )
    low, high = _shared_bounds(p, obs.dtype, obs.device)
    return obs.clamp(low, high)
