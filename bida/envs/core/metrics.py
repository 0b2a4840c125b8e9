"""Geometry behind the metrics: box clearance between road users and onset counting.

Both work on torch tensors of any batch shape (used by the envs and the batched world).
"""

from __future__ import annotations

import torch
from torch import Tensor


def box_clearance(ego: Tensor, ego_size: Tensor, others: Tensor, other_size: Tensor) -> Tensor:
    """Gap [m] between the ego's box and each other box, 0 when they touch.

    `ego` is ``[..., 3]`` (x, y, heading), `others` ``[..., N, 3]``; sizes are ``[..., 2]`` /
    ``[..., N, 2]`` (length, width). The other box is projected on the ego's axes, so the gap is
    exact for parallel boxes and a close lower bound otherwise.
    """
    heading = ego[..., 2:3]
    cos, sin = torch.cos(heading), torch.sin(heading)
    dx = others[..., 0] - ego[..., 0:1]
    dy = others[..., 1] - ego[..., 1:2]
    along = dx * cos + dy * sin
    across = -dx * sin + dy * cos
    rel_heading = others[..., 2] - heading
    c, s = torch.cos(rel_heading).abs(), torch.sin(rel_heading).abs()
    half_l, half_w = other_size[..., 0] / 2, other_size[..., 1] / 2
    extent_along = half_l * c + half_w * s + ego_size[..., 0:1] / 2
    extent_across = half_l * s + half_w * c + ego_size[..., 1:2] / 2
    gap_along = (along.abs() - extent_along).clamp(min=0.0)
    gap_across = (across.abs() - extent_across).clamp(min=0.0)
    return torch.hypot(gap_along, gap_across)


def count_onsets(previous: Tensor, current: Tensor) -> Tensor:
    """How many flags turned on between two boolean ``[..., N]`` masks."""
    return (current & ~previous).sum(-1)


def braking_caused(accel: Tensor, caused: Tensor, dx: Tensor, dy: Tensor, radius: float) -> Tensor:
    """Road users whose braking eq. 8 and the invasive-action count charge to the ego: braking
    (`accel` < 0), `caused` by it, within `radius` of it (offsets `dx`, `dy` from the ego)."""
    return caused & (torch.hypot(dx, dy) <= radius) & (accel < 0)
