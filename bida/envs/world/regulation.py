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

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.world.lanes import ROUTE, LaneTable
from bida.envs.world.models import MODEL, corners_inside

PREDICTION_TIMES = torch.arange(0.25, 3.0, 0.25).tolist()
"""``RegulatedRoad.is_conflict_possible``'s prediction times [s]."""
CONFLICT_SCALE = (1.5, 0.9)
"""... and its rectangles: 1.5 x length, 0.9 x width."""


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
            *self._predict(),
            s["x"],
            s["y"],
            s["heading"],
            lanes.priority[s["lane"]],
            s["present"],
            self._sv,
            s["lane"],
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


def priority_yields(
    x: Tensor,
    y: Tensor,
    h: Tensor,
    x_now: Tensor,
    y_now: Tensor,
    h_now: Tensor,
    priority: Tensor,
    present: Tensor,
    regulated: Tensor,
    lane: Tensor,
) -> tuple[Tensor, Tensor]:
    """The rule's verdict for road users ``[..., N]`` predicted at poses `x, y, h`
    ``[..., N, T]`` (their current poses, lane priorities and lanes ``[..., N]``): which of the
    `regulated` ones must stop, and for whom (the highest column it yields to, else -1).
    Shared by the world and the search's interactive model."""
    n = x.shape[-2]
    upper = torch.ones(n, n, dtype=torch.bool, device=x.device).triu(1)
    length, width = MODEL.length * CONFLICT_SCALE[0], MODEL.width * CONFLICT_SCALE[1]
    both = present[..., :, None] & present[..., None, :] & upper
    if x.device.type == "cpu":  # only the pairs that can come close (highway-env's pre-check)
        # pairs whose swept boxes (over all times) come within a length of each other
        low_x, high_x = x.amin(-1).minimum(x_now), x.amax(-1).maximum(x_now)
        low_y, high_y = y.amin(-1).minimum(y_now), y.amax(-1).maximum(y_now)
        apart = (low_x[..., None, :] - high_x[..., :, None] > MODEL.length) | (
            low_x[..., :, None] - high_x[..., None, :] > MODEL.length
        )
        apart |= (low_y[..., None, :] - high_y[..., :, None] > MODEL.length) | (
            low_y[..., :, None] - high_y[..., None, :] > MODEL.length
        )
        pairs = (both & ~apart).reshape(-1, n, n)
        scene, i, j = pairs.nonzero(as_tuple=True)
        rows = lambda v, k: v.reshape(-1, v.shape[-1]).index_select(0, scene * n + k)  # noqa: E731
        xi, yi, hi, xj, yj, hj = (rows(v, k) for k in (i, j) for v in (x, y, h))  # [K, T]
        near = torch.hypot(xj - xi, yj - yi) <= MODEL.length
        k, t = near.nonzero(as_tuple=True)
        hit = corners_inside(
            xi[k, t], yi[k, t], hi[k, t], xj[k, t], yj[k, t], hj[k, t], length, width
        )
        conflict = torch.zeros_like(pairs)
        conflict[scene[k[hit]], i[k[hit]], j[k[hit]]] = True
        conflict = conflict.view_as(both)
        now = lambda v, k: v.reshape(-1).index_select(0, scene * n + k)[:, None]  # noqa: E731
        xi0, yi0, hi0, xj0, yj0, hj0 = (now(v, k) for k in (i, j) for v in (x_now, y_now, h_now))
        in_path = torch.zeros_like(pairs)  # [.., a, b]: a stands in b's path
        for (ax, ay, ah), (bx, by, bh), a, b in (
            ((xi0, yi0, hi0), (xj, yj, hj), i, j),
            ((xj0, yj0, hj0), (xi, yi, hi), j, i),
        ):
            near = torch.hypot(bx - ax, by - ay) <= MODEL.length
            k, t = near.nonzero(as_tuple=True)
            hit = corners_inside(
                ax[k, 0], ay[k, 0], ah[k, 0], bx[k, t], by[k, t], bh[k, t], length, width
            )
            in_path[scene[k[hit]], a[k[hit]], b[k[hit]]] = True
        in_path = in_path.view_as(both)
    else:
        xi, yi, hi = x[..., :, None, :], y[..., :, None, :], h[..., :, None, :]
        xj, yj, hj = x[..., None, :, :], y[..., None, :, :], h[..., None, :, :]
        near = (torch.hypot(xj - xi, yj - yi) <= MODEL.length) & both[..., None]
        conflict = (near & corners_inside(xi, yi, hi, xj, yj, hj, length, width)).any(-1)
        ax, ay, ah = (v[..., :, None, None] for v in (x_now, y_now, h_now))
        near = (torch.hypot(xj - ax, yj - ay) <= MODEL.length) & present[..., :, None, None]
        in_path = (near & corners_inside(ax, ay, ah, xj, yj, hj, length, width)).any(-1)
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
