"""highway-env's ``RegulatedRoad`` priority rule for the batched T-intersection.

Every half second each vehicle is predicted 3 s ahead at constant speed along its route; of each
pair whose (enlarged) boxes then meet, the one on the lower-priority lane (or, on equal priority,
the one further ahead) stops until the next round releases it to the speed limit.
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
    over its ``state``, ``lanes``, ``times`` and pair masks)."""

    state: TensorDict
    lanes: LaneTable
    times: Tensor
    n: int
    device: torch.device
    _upper: Tensor
    _sv: Tensor

    def _regulate(self) -> None:
        """``RegulatedRoad.enforce_road_rules``: release last round's yielders (to the speed
        limit), then make the lower-priority vehicle of each predicted conflict stop."""
        s, lanes = self.state, self.lanes
        release = s["yielding"]
        s["target_speed"] = torch.where(release, lanes.speed_limit[s["lane"]], s["target_speed"])
        s["yielding"] = torch.zeros_like(release)
        x, y, h = self._predict()
        length, width = MODEL.length * CONFLICT_SCALE[0], MODEL.width * CONFLICT_SCALE[1]
        xi, yi, hi = x[:, :, None], y[:, :, None], h[:, :, None]
        xj, yj, hj = x[:, None], y[:, None], h[:, None]
        both = s["present"][:, :, None] & s["present"][:, None] & self._upper
        near = (torch.hypot(xj - xi, yj - yi) <= MODEL.length) & both[..., None]
        if self.device.type == "cpu":  # only the close pairs (highway-env's pre-check)
            b, i, j, t = near.nonzero(as_tuple=True)
            hit = corners_inside(
                x[b, i, t],
                y[b, i, t],
                h[b, i, t],
                x[b, j, t],
                y[b, j, t],
                h[b, j, t],
                length,
                width,
            )
            conflict = torch.zeros_like(both)
            conflict[b[hit], i[hit], j[hit]] = True
        else:
            conflict = (near & corners_inside(xi, yi, hi, xj, yj, hj, length, width)).any(-1)
        conflict = conflict | conflict.transpose(1, 2)
        priority = lanes.priority[s["lane"]]
        dx = s["x"][:, None] - s["x"][:, :, None]
        dy = s["y"][:, None] - s["y"][:, :, None]
        ahead = torch.cos(s["heading"])[..., None] * dx + torch.sin(s["heading"])[..., None] * dy
        pi, pj = priority[:, :, None], priority[:, None]
        first_yields = (pi < pj) | ((pi == pj) & (ahead > ahead.transpose(1, 2)))  # pair (i, j)
        yields = conflict & torch.where(self._upper, first_yields, ~first_yields.transpose(1, 2))
        yields = yields & self._sv[None, :, None]
        new = yields.any(-1)
        last = torch.where(yields, torch.arange(self.n, device=self.device), -1).amax(-1)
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
        x, y = lanes.position(current, lon)
        return x, y, lanes.heading_at(current, lon)
