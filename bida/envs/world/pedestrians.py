"""The pedestrians of the batched T-intersection: highway-env scenario's ``Pedestrian`` for
every crosswalk walker at once (walking, kerb waits, blocked by standing vehicles, contacts),
and which crosswalks are busy for the vehicles' stops."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.core.spawn import WAITS
from bida.envs.core.vehicle import DEVIATIONS
from bida.envs.scenarios.pedestrians import CROSSWALK_LANES_AHEAD, Pedestrian
from bida.envs.world.lanes import ROUTE, LaneTable
from bida.envs.world.models import MODEL, rectangles_overlap

WALKER_REACH = (
    math.hypot(MODEL.length, MODEL.width) + math.hypot(Pedestrian.LENGTH, Pedestrian.WIDTH)
) / 2
"""Centre distance below which a vehicle and a pedestrian may touch (half diagonals) [m]."""


def nearest_stop_line(distance: Tensor, counts: Tensor) -> tuple[Tensor, Tensor]:
    """(distance [m] to the nearest stop line that `counts`, floored at 0; whether there is
    one) from a road user's distances ``[..., S]`` to stop lines on its route (nan: not
    crossed) and which count (``[..., S]``: of a busy crosswalk, on a lane near enough). A line
    up to half a vehicle length behind its centre still counts (``JunctionRoad``). Shared by
    the reactive prediction's vehicles and the search's ego."""
    valid = (distance > -MODEL.length / 2) & counts
    nearest = torch.where(valid, distance, math.inf).amin(-1)
    stopping = nearest.isfinite()
    return torch.where(stopping, nearest, 0.0).clamp(min=0), stopping


def entering_carriageway(start: Tensor, end: Tensor, along: Tensor, after: Tensor) -> Tensor:
    """Steps from `along` to `after` that leave the kerb for the carriageway [start, end]."""
    on_road = lambda a: (start <= a) & (a <= end)  # noqa: E731
    return ~on_road(along) & on_road(after)


def blockers(
    px: Tensor,
    py: Tensor,
    qx: Tensor,
    qy: Tensor,
    entering: Tensor,
    x: Tensor,
    y: Tensor,
    heading: Tensor,
    speed: Tensor,
    present: Tensor,
) -> Tensor:
    """Which vehicles ``[..., N]`` keep each pedestrian ``[..., P]`` at (`qx`, `qy`) from its
    next position `px`, `py` (``Pedestrian.blockers_at``), ``[..., P, N]``: a step towards a
    vehicle within touching distance of it, or, when the step is `entering` the carriageway, one
    in front of a vehicle heading its way unable to stop before it at
    ``DEVIATIONS.pedestrian_braking``. Shared by the world and the search's interactive
    prediction."""
    args = (px, py, qx, qy, entering, x, y, heading, speed, present)
    return _blocking(*args).movedim((0, 1), (-1, -2))


def steps_blocked(*args: Tensor) -> Tensor:
    """Pedestrians ``[..., P]`` that do not take their step: :func:`blockers` by anyone."""
    return _blocking(*args).any(0).movedim(0, -1)


def _blocking(*args: Tensor) -> Tensor:
    """:func:`blockers` as ``[N, P, ...]``: the vehicles and pedestrians lead, so that the
    pairwise terms run over the batch as whole contiguous slices (broadcasting a small last
    dimension against another is several times slower)."""
    px, py, qx, qy, entering, x, y, heading, speed, present = (
        a.movedim(-1, 0).contiguous() for a in args
    )
    user = lambda v: v[:, None]  # noqa: E731  [N, 1, ...]
    dx, dy = px - user(x), py - user(y)  # [N, P, ...]
    distance = torch.hypot(dx, dy)
    now = torch.hypot(qx - user(x), qy - user(y))
    closing = user(speed) * (dx * user(torch.cos(heading)) + dy * user(torch.sin(heading))) > 0
    stopping = user(speed**2 / (2 * DEVIATIONS.pedestrian_braking) + WALKER_REACH)
    touching = (distance < WALKER_REACH) & (distance < now)
    blocked = touching | (entering & closing & (distance < stopping))
    return blocked & user(present)


def occupied_crosswalks(
    cw: Tensor,
    along: Tensor,
    forward: Tensor,
    walking: Tensor,
    start: Tensor,
    end: Tensor,
    margin: float,
    crosswalks: int,
) -> Tensor:
    """Crosswalks ``[..., C]`` with a pedestrian ``[..., P]`` on the carriageway [start, end]
    or walking towards it within `margin` (``JunctionRoad``'s busy crosswalks, which vehicles
    stop for). Shared by the world and the search's interactive prediction."""
    on_road = (start <= along) & (along <= end)
    coming = walking & torch.where(
        along < start, forward & (start - along <= margin), ~forward & (along - end <= margin)
    )
    onehot = torch.nn.functional.one_hot(cw, crosswalks).bool()
    return (onehot & (on_road | coming)[..., None]).any(-2)


class CrosswalkPedestrians:
    """Pedestrian steps and crosswalk stops of
    :class:`~bida.envs.world.intersection.IntersectionWorld` (a mixin over its ``state``, lanes,
    crosswalk tensors ``cw_*`` and stop lines ``stops``)."""

    state: TensorDict
    p: object
    dtype: torch.dtype
    crosswalks: list
    cw_start: Tensor
    cw_dir: Tensor
    cw_length: Tensor
    cw_from: Tensor
    cw_to: Tensor
    stops: Tensor
    lanes: LaneTable
    device: torch.device

    def _place_walkers(self, state: TensorDict) -> None:
        state["walk_x"], state["walk_y"], state["walk_heading"] = self._walker_pose(
            state["walk_crosswalk"], state["walk_along"], state["walk_forward"]
        )

    def _walker_pose(self, cw: Tensor, along: Tensor, forward: Tensor) -> tuple[Tensor, ...]:
        """(x, y, heading) of pedestrians `along` their crosswalks `cw`, walking `forward`."""
        ux, uy = self.cw_dir[cw, 0], self.cw_dir[cw, 1]
        sign = torch.where(forward, 1.0, -1.0).to(self.dtype)
        x, y = self.cw_start[cw, 0] + along * ux, self.cw_start[cw, 1] + along * uy
        return x, y, torch.atan2(sign * uy, sign * ux)

    def _crosswalk_stop(self) -> tuple[Tensor, Tensor]:
        """(distance to the stop line of the next occupied crosswalk on the current lane or the
        next ``CROSSWALK_LANES_AHEAD`` of the route, whether there is one) [B, N], as
        ``JunctionRoad``."""
        s, lanes = self.state, self.lanes
        lane, route, pos = s["lane"], s["route"], s["route_pos"]
        slots = torch.arange(ROUTE, device=self.device)
        in_rest = (route == lane[..., None]) & (slots >= pos[..., None])
        k = torch.where(in_rest.any(-1), in_rest.long().argmax(-1) + 1, pos)
        along, _ = self._lane_coordinates(lane)
        occupied = self._occupied_crosswalks()  # [B, C]
        offset, current = -along, lane
        distances, exists = (
            [self.stops[lane] - along[..., None]],
            [torch.ones_like(k, dtype=torch.bool)],
        )
        for ahead in range(CROSSWALK_LANES_AHEAD):
            offset = offset + lanes.length[current]
            current = route.gather(-1, (k + ahead).clamp(max=ROUTE - 1)[..., None]).squeeze(-1)
            distances.append(offset[..., None] + self.stops[current])
            exists.append(k + ahead < ROUTE)
        distance = torch.stack(distances, -2)  # [B, N, 1 + lanes ahead, C]
        valid = (
            ~distance.isnan()
            & (distance > -MODEL.length / 2)
            & occupied[:, None, None, :]
            & torch.stack(exists, -1)[..., None]
        )
        flat, ok = distance.flatten(-2), valid.flatten(-2)
        first = ok.long().argmax(-1, keepdim=True)
        return flat.gather(-1, first).squeeze(-1).clamp(min=0), ok.any(-1)

    def _occupied_crosswalks(self) -> Tensor:
        """Crosswalks [B, C] with a pedestrian on the road or about to step onto it."""
        s, cw = self.state, self.state["walk_crosswalk"]
        return occupied_crosswalks(
            cw,
            s["walk_along"],
            s["walk_forward"],
            s["walk_v"] != 0,
            self.cw_from[cw],
            self.cw_to[cw],
            self.p.pedestrian_approach_margin,
            len(self.crosswalks),
        )

    def _walk(self, dt: float) -> None:
        """:class:`bida.envs.pedestrians.Pedestrian` ``step`` for every pedestrian."""
        s = self.state
        waiting = s["walk_wait"] > 0
        wait = (s["walk_wait"] - dt).clamp(min=0)
        sign = torch.where(s["walk_forward"], 1.0, -1.0).to(self.dtype)
        along = s["walk_along"] + sign * s["walk_speed"] * dt
        cw = s["walk_crosswalk"]
        blocking = self._blockers(cw, along)
        blocked = ~waiting & blocking.any(-1)
        s["walk_held"] = ~waiting & blocking[..., 0]
        moving = ~waiting & ~blocked
        out = moving & ((along < 0) | (along > self.cw_length[cw]))
        turn = s["walk_turns"].clamp(max=WAITS - 1)
        draw = s["walk_waits"].gather(-1, turn[..., None]).squeeze(-1)
        s["walk_v"] = torch.where(
            waiting,
            torch.where(wait > 0, 0.0, s["walk_speed"]),
            torch.where(moving & ~out, s["walk_speed"], 0.0),
        )
        s["walk_wait"] = torch.where(waiting, wait, torch.where(out, draw, s["walk_wait"]))
        along = torch.minimum(along.clamp(min=0), self.cw_length[cw])
        s["walk_along"] = torch.where(moving, along, s["walk_along"])
        s["walk_forward"] = s["walk_forward"] ^ out
        s["walk_turns"] = s["walk_turns"] + out.long()
        pose = self._walker_pose(cw, s["walk_along"], s["walk_forward"])
        for key, value in zip(("walk_x", "walk_y", "walk_heading"), pose, strict=True):
            s[key] = torch.where(moving, value, s[key])

    def _blockers(self, cw: Tensor, along: Tensor) -> Tensor:
        """The vehicles [B, P, N] that keep each pedestrian from its step to `along`
        (``Pedestrian.blockers_at``)."""
        s = self.state
        px, py, _ = self._walker_pose(cw, along, s["walk_forward"])
        entering = entering_carriageway(self.cw_from[cw], self.cw_to[cw], s["walk_along"], along)
        vehicles = (s[key] for key in ("x", "y", "heading", "speed", "present"))
        return blockers(px, py, s["walk_x"], s["walk_y"], entering, *vehicles)

    def _walker_contact(self) -> tuple[Tensor, Tensor]:
        """(vehicles touching a pedestrian [B, N], pedestrians touched [B, P])."""
        s = self.state
        xv, yv, hv = s["x"][:, :, None], s["y"][:, :, None], s["heading"][:, :, None]
        xp, yp, hp = s["walk_x"][:, None], s["walk_y"][:, None], s["walk_heading"][:, None]
        close = torch.hypot(xp - xv, yp - yv) <= WALKER_REACH
        touch = close & rectangles_overlap(
            xv, yv, hv, xp, yp, hp, MODEL.length, MODEL.width, (Pedestrian.LENGTH, Pedestrian.WIDTH)
        )
        touch = touch & s["present"][..., None]
        return touch.any(-1), touch.any(1)
