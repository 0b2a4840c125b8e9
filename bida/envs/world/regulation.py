"""highway-env's ``RegulatedRoad`` priority rule for the batched T-intersection.

Every half second each vehicle is predicted 3 s ahead at constant speed along its route; of each
pair whose (enlarged) boxes then meet, the one on the lower-priority lane (or, on equal priority,
the one further ahead) stops until the next round releases it to the speed limit. One deviation
(``JunctionRoad`` makes it too; docs/scenarios.md, "Deviations from highway-env"): of a pair on
different lanes where one already stands in the other's predicted path and not the other way
round, the other one stops, whatever the lanes' priorities. Under highway-env's rule a vehicle
turning left across the main road that had started its turn stopped on the main road's lane,
and the main road's vehicle, which neither yields to it nor follows it, drove into it; the
wrecks slid on into the ego.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.world.lanes import ROUTE, LaneTable
from bida.envs.world.models import MODEL, corners_inside

PREDICTION_TIMES = torch.arange(0.25, 3.0, 0.25).tolist()
"""``RegulatedRoad.is_conflict_possible``'s prediction times [s]."""
CONFLICT_SIZE = (MODEL.length * 1.5, MODEL.width * 0.9)
"""... and its rectangles: 1.5 x length, 0.9 x width [m]."""


class PriorityRegulation:
    """The regulation step of :class:`~bida.envs.world.intersection.IntersectionWorld` (a mixin
    over its ``state``, ``lanes``, ``times`` and SV mask)."""

    state: TensorDict
    lanes: LaneTable
    times: Tensor
    device: torch.device
    _sv: Tensor

    def _regulate(self) -> None:
        """``RegulatedRoad.enforce_road_rules``: release last round's yielders (to the speed
        limit), then make the lower-priority vehicle of each predicted conflict stop."""
        s, lanes = self.state, self.lanes
        release = s["yielding"]
        s["target_speed"] = torch.where(release, lanes.speed_limit[s["lane"]], s["target_speed"])
        new, last = priority_yields(
            RuleInputs(
                *(v.movedim(-1, 0) for v in self._predict()),
                s["x"],
                s["y"],
                s["heading"],
                lanes.priority[s["lane"]],
                s["present"],
                self._sv,
                s["lane"],
            )
        )
        s["target_speed"] = torch.where(new, torch.zeros_like(s["target_speed"]), s["target_speed"])
        s["yielding"] = new
        s["yield_to"] = torch.where(new, last, s["yield_to"])

    def _predict(self) -> tuple[Tensor, Tensor, Tensor]:
        """``predict_trajectory_constant_speed``: positions and headings [B, N, T] along the
        rest of each route, from the coordinate on the current lane."""
        s, lanes = self.state, self.lanes
        along, _ = self._lane_coordinates(s["lane"])
        rest = torch.arange(ROUTE, device=self.device) + s["route_pos"][..., None]
        lanes_ahead = torch.where(
            rest < ROUTE, s["route"].gather(-1, rest.clamp(max=ROUTE - 1)), -1
        )
        used_up = s["route_pos"] >= ROUTE
        lanes_ahead[..., 0] = torch.where(used_up, s["lane"], lanes_ahead[..., 0])
        count = torch.where(used_up, 1, ROUTE - s["route_pos"])[..., None]
        lon = along[..., None] + s["speed"][..., None] * self.times
        k = torch.zeros_like(lon, dtype=torch.long)
        current = lanes_ahead[..., :1].expand_as(k)
        for _ in range(ROUTE - 1):
            advance = (k + 1 < count) & (lon > lanes.length[current])
            lon = lon - torch.where(advance, lanes.length[current], torch.zeros_like(lon))
            k = k + advance.long()
            current = lanes_ahead.gather(-1, k)
        return lanes.pose(current, lon)


class RuleInputs(NamedTuple):
    """What the rule judges, for road users ``[..., N]``: their poses predicted at its times
    ``[T, ..., N]`` (times lead: reductions over them, and broadcasts against them, run over
    whole contiguous slices), their current poses, lane priorities, presence, whether the rule
    regulates them (the ego: no) and lanes ``[..., N]``."""

    x: Tensor
    y: Tensor
    h: Tensor
    x_now: Tensor
    y_now: Tensor
    h_now: Tensor
    priority: Tensor
    present: Tensor
    regulated: Tensor
    lane: Tensor


def priority_yields(rule: RuleInputs) -> tuple[Tensor, Tensor]:
    """The rule's verdict: which of the regulated road users must stop, and for whom (the
    highest column each yields to, else -1), ``[..., N]`` each. On the CPU over the pairs that
    can come close (:func:`yields_by_pairs`), elsewhere all pairs at once (:func:`yields_dense`).
    Shared by the world and the search's interactive model."""
    verdict = yields_by_pairs if rule.x.device.type == "cpu" else yields_dense
    return verdict(rule)


def yields_dense(rule: RuleInputs) -> tuple[Tensor, Tensor]:
    """:func:`priority_yields` over every pair and time at once (no host sync)."""
    x, y, h, x_now, y_now, h_now, priority, present, regulated, lane = rule
    n = x.shape[-1]
    upper = torch.ones(n, n, dtype=torch.bool, device=x.device).triu(1)
    length, width = CONFLICT_SIZE
    both = present[..., :, None] & present[..., None, :] & upper
    xi, yi, hi = x[..., :, None], y[..., :, None], h[..., :, None]
    xj, yj, hj = x[..., None, :], y[..., None, :], h[..., None, :]
    near = (torch.hypot(xj - xi, yj - yi) <= MODEL.length) & both
    conflict = (near & corners_inside(xi, yi, hi, xj, yj, hj, length, width)).any(0)
    ax, ay, ah = (v[..., :, None] for v in (x_now, y_now, h_now))
    near = (torch.hypot(xj - ax, yj - ay) <= MODEL.length) & present[..., :, None]
    in_path = (near & corners_inside(ax, ay, ah, xj, yj, hj, length, width)).any(0)
    in_path = in_path & present[..., None, :] & ~torch.eye(n, dtype=torch.bool, device=x.device)
    conflict = conflict | conflict.transpose(-1, -2)
    dx = x_now[..., None, :] - x_now[..., :, None]
    dy = y_now[..., None, :] - y_now[..., :, None]
    ahead = torch.cos(h_now)[..., None] * dx + torch.sin(h_now)[..., None] * dy
    pi, pj = priority[..., :, None], priority[..., None, :]
    first_yields = (pi < pj) | ((pi == pj) & (ahead > ahead.transpose(-1, -2)))  # pair (i, j)
    # the deviation: on different lanes, the one whose path the other already stands in yields
    blocked = in_path.transpose(-1, -2)  # [i, j]: j stands in i's path
    decided = (blocked != in_path) & (lane[..., :, None] != lane[..., None, :])
    first_yields = torch.where(decided, blocked, first_yields)
    yields = conflict & torch.where(upper, first_yields, ~first_yields.transpose(-1, -2))
    yields = yields & regulated[..., :, None]
    columns = torch.arange(n, device=x.device)
    return yields.any(-1), torch.where(yields, columns, -1).amax(-1)


def yields_by_pairs(rule: RuleInputs) -> tuple[Tensor, Tensor]:
    """:func:`priority_yields` with highway-env's pre-check: only the pairs whose swept boxes
    come within a length of each other are tested, only the conflicting ones judged."""
    x, y, h, x_now, y_now, h_now, priority, present, regulated, lane = rule
    times, n = x.shape[0], x.shape[-1]
    priority, present, regulated, lane = (
        v.expand_as(x_now) for v in (priority, present, regulated, lane)
    )
    upper = torch.ones(n, n, dtype=torch.bool, device=x.device).triu(1)
    both = present[..., :, None] & present[..., None, :] & upper
    low_x, high_x = x.amin(0).minimum(x_now), x.amax(0).maximum(x_now)
    low_y, high_y = y.amin(0).minimum(y_now), y.amax(0).maximum(y_now)
    gap = lambda low, high: torch.maximum(  # noqa: E731
        low[..., None, :] - high[..., :, None], low[..., :, None] - high[..., None, :]
    )
    close = torch.maximum(gap(low_x, high_x), gap(low_y, high_y)) <= MODEL.length
    scene, i, j = (both & close).reshape(-1, n, n).nonzero(as_tuple=True)
    row_i, row_j = scene * n + i, scene * n + j  # the pair's road users, flat
    paths = [v.reshape(times, -1) for v in (x, y, h)]
    path_i, path_j = ([p.index_select(1, r) for p in paths] for r in (row_i, row_j))  # [T, K]
    conflict = _meet(path_i, path_j)
    row_i, row_j, i, j = (v[conflict] for v in (row_i, row_j, i, j))
    path_i, path_j = ([p[:, conflict] for p in path] for path in (path_i, path_j))
    now = [v.reshape(-1) for v in (x_now, y_now, h_now)]
    now_i, now_j = ([v.index_select(0, r)[None] for v in now] for r in (row_i, row_j))
    # the deviation: on different lanes, the one whose path the other already stands in yields
    pair = lambda a, b: [torch.cat(v, 1) for v in zip(a, b, strict=True)]  # noqa: E731
    blocks = _meet(pair(now_j, now_i), pair(path_i, path_j))
    j_blocks_i, i_blocks_j = blocks[: len(i)], blocks[len(i) :]
    flat_lane, flat_priority = lane.reshape(-1), priority.reshape(-1)
    decided = (j_blocks_i != i_blocks_j) & (flat_lane[row_i] != flat_lane[row_j])
    ahead = lambda a, b: torch.cos(a[2]) * (b[0] - a[0]) + torch.sin(a[2]) * (b[1] - a[1])  # noqa: E731
    p_i, p_j = flat_priority[row_i], flat_priority[row_j]
    i_yields = (p_i < p_j) | ((p_i == p_j) & (ahead(now_i, now_j) > ahead(now_j, now_i))[0])
    i_yields = torch.where(decided, j_blocks_i, i_yields)
    yielder, column = torch.where(i_yields, row_i, row_j), torch.where(i_yields, j, i)
    regulated_yielder = regulated.reshape(-1)[yielder]
    yielder, column = yielder[regulated_yielder], column[regulated_yielder]
    yielding = torch.zeros(present.numel(), dtype=torch.bool, device=x.device)
    yielding[yielder] = True
    to = torch.full_like(yielding, -1, dtype=torch.long)
    to.scatter_reduce_(0, yielder, column, "amax")
    return yielding.view_as(x_now), to.view_as(x_now)


def _meet(a: list[Tensor], b: list[Tensor]) -> Tensor:
    """Whether the conflict rectangles at poses a (x, y, heading; ``[T, K]`` or ``[1, K]``) and
    b ``[T, K]`` meet at any time ``[K]``."""
    near = torch.hypot(b[0] - a[0], b[1] - a[1]) <= MODEL.length
    t, k = near.nonzero(as_tuple=True)
    at = lambda v: v.expand_as(near)[t, k]  # noqa: E731
    hit = corners_inside(*(at(v) for v in a), *(at(v) for v in b), *CONFLICT_SIZE)
    met = torch.zeros(near.shape[1], dtype=torch.bool, device=near.device)
    met[k[hit]] = True
    return met
