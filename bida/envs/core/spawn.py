"""Initial scenes of both scenarios, sampled as tensors: one definition for highway-env and the
batched worlds (a highway-env reset draws a batch of one).

Highway: each surrounding vehicle gets a desired speed U(sv_speed), a lane and a position in the
spawn window around the ego, at least ``spawn_gap + spawn_headway * max(speed, other's speed)`` from
every vehicle already placed in its lane; where 50 draws all fail, the window grows 20 m ahead.
The ego's target lane is uniform among the lanes ``target_lane_distance`` away. The T: see
:func:`sample_intersection_scene`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from bida.envs.core.units import KMH
from bida.envs.core.vehicle import MODEL

DRAWS = 50
GROWTH = 20.0


def _uniform(shape, low: float, high: float, generator: torch.Generator) -> torch.Tensor:
    return low + (high - low) * torch.rand(shape, generator=generator, dtype=torch.float64)


def sample_highway_scene(p, batch: int, generator: torch.Generator) -> TensorDict:
    """``[batch]`` scenes: ego lane, target lane, and per SV lane / x / speed / IDM delta."""
    n = p.vehicles_count
    ego_lane = torch.randint(p.lanes, (batch,), generator=generator)
    near, far = p.target_lane_distance
    distance = (torch.arange(p.lanes)[None] - ego_lane[:, None]).abs()
    allowed = ((distance >= near) & (distance <= far)).double()
    target_lane = torch.multinomial(allowed, 1, generator=generator).squeeze(-1)
    low, high = p.sv_speed_kmh
    speed = _uniform((batch, n), low * KMH, high * KMH, generator)
    ego_speed = torch.full((batch,), p.ego_speed_kmh * KMH, dtype=torch.float64)
    placed_lane = [ego_lane]
    placed_x = [torch.full((batch,), float(p.ego_start), dtype=torch.float64)]
    placed_speed = [ego_speed]
    behind, ahead = p.spawn_window
    ahead = torch.full((batch,), float(ahead), dtype=torch.float64)
    rows = torch.arange(batch)
    for k in range(n):
        chosen_lane = torch.zeros(batch, dtype=torch.long)
        chosen_x = torch.zeros(batch, dtype=torch.float64)
        todo = torch.ones(batch, dtype=torch.bool)
        lanes, xs, speeds = (torch.stack(t, -1) for t in (placed_lane, placed_x, placed_speed))
        while todo.any():
            lane = torch.randint(p.lanes, (batch, DRAWS), generator=generator)
            u = torch.rand((batch, DRAWS), generator=generator, dtype=torch.float64)
            x = p.ego_start + behind + (ahead[:, None] - behind) * u
            need = p.spawn_gap + p.spawn_headway * torch.maximum(
                speed[:, k, None, None], speeds[:, None]
            )
            clash = (lane[..., None] == lanes[:, None]) & (
                (x[..., None] - xs[:, None]).abs() < need
            )
            ok = ~clash.any(-1)
            found = ok.any(-1) & todo
            first = ok.double().argmax(-1)
            chosen_lane = torch.where(found, lane[rows, first], chosen_lane)
            chosen_x = torch.where(found, x[rows, first], chosen_x)
            todo = todo & ~found
            ahead = torch.where(todo, ahead + GROWTH, ahead)
        placed_lane.append(chosen_lane)
        placed_x.append(chosen_x)
        placed_speed.append(speed[:, k])
    delta = _uniform((batch, n), *MODEL.delta_range, generator)
    return TensorDict(
        {
            "ego_lane": ego_lane,
            "target_lane": target_lane,
            "ego_speed": ego_speed,
            "lane": torch.stack(placed_lane[1:], -1)
            if n
            else torch.zeros(batch, 0, dtype=torch.long),
            "x": torch.stack(placed_x[1:], -1) if n else torch.zeros(batch, 0, dtype=torch.float64),
            "speed": speed,
            "delta": delta,
        },
        batch_size=[batch],
    )


TRIES = 20  # draws per surrounding vehicle at the T before the slot stays empty
WAITS = 6  # kerb waits drawn per pedestrian (a 30 s episode has room for 2-3)


def sample_intersection_scene(p, junction, batch: int, generator: torch.Generator) -> TensorDict:
    """``[batch]`` initial scenes of the T: per SV slot a route (index into
    ``TJunction.route_names``), its position ``s`` on the route's first lane, start and desired
    speed, IDM delta and whether the slot is filled; per pedestrian its crosswalk, position
    along it, walking speed and direction.

    A vehicle starts ``spawn_range`` metres before the junction, at least ``spawn_gap`` from
    anyone on its lane (the ego included); one entering from the side road starts behind the
    ego at most at the ego's speed. A slot whose ``TRIES`` draws all fail stays empty.
    """
    names = junction.route_names
    weights = torch.tensor([float(getattr(p.routes, k)) for k in names], dtype=torch.float64)
    first = [junction.routes[k][0] for k in names]
    entries = sorted(set(first) | {junction.ego_route[0]})
    lane_key = torch.tensor([entries.index(lane) for lane in first])
    length = torch.tensor([junction.lane_length(lane) for lane in first], dtype=torch.float64)
    side = torch.tensor([k == "side_right_out" for k in names])
    ego_s = junction.lane_length(junction.ego_route[0]) - p.ego_start_distance
    ego_key = entries.index(junction.ego_route[0])
    ego_speed = p.ego_speed_kmh * KMH
    rows = torch.arange(batch)
    placed_key = [torch.full((batch,), ego_key)]
    placed_s = [torch.full((batch,), ego_s, dtype=torch.float64)]
    columns: dict[str, list[torch.Tensor]] = {k: [] for k in ("route", "s", "speed", "desired")}
    present = []
    for _ in range(p.vehicles_count):
        route = torch.multinomial(weights.expand(batch, -1), TRIES, True, generator=generator)
        s = length[route] - _uniform((batch, TRIES), *p.spawn_range, generator)
        desired = _uniform((batch, TRIES), *p.sv_speed_kmh, generator) * KMH
        speed = desired.clone()
        behind_ego = side[route]
        s = torch.where(behind_ego, s.clamp(max=ego_s - 2 * p.spawn_gap), s)
        speed = torch.where(behind_ego, speed.clamp(max=ego_speed), speed)
        keys, where = torch.stack(placed_key, -1), torch.stack(placed_s, -1)
        clash = (lane_key[route][..., None] == keys[:, None]) & (
            (s[..., None] - where[:, None]).abs() < p.spawn_gap
        )
        ok = ~clash.any(-1) & ~(behind_ego & (s < 0))
        found = ok.any(-1)
        pick = ok.double().argmax(-1)
        chosen = {"route": route, "s": s, "speed": speed, "desired": desired}
        for key, values in chosen.items():
            columns[key].append(values[rows, pick])
        present.append(found)
        placed_key.append(torch.where(found, lane_key[route[rows, pick]], -2))
        placed_s.append(columns["s"][-1])
    crosswalks = junction.crosswalks(p.crosswalk_width, p.kerb_width)
    per = p.pedestrians_per_crosswalk
    walk_cw = torch.arange(len(crosswalks)).repeat_interleave(per).expand(batch, -1)
    cw_length = torch.tensor([cw.length for cw in crosswalks], dtype=torch.float64)
    m = walk_cw.shape[-1]
    scene = {
        key: torch.stack(values, -1) if values else torch.zeros(batch, 0, dtype=torch.float64)
        for key, values in columns.items()
    }
    scene["route"] = scene["route"].long()
    scene["present"] = (
        torch.stack(present, -1) if present else torch.zeros(batch, 0, dtype=torch.bool)
    )
    scene["delta"] = _uniform((batch, p.vehicles_count), *MODEL.delta_range, generator)
    scene["walk_crosswalk"] = walk_cw.clone()
    scene["walk_along"] = _uniform((batch, m), 0.0, 1.0, generator) * cw_length[walk_cw]
    scene["walk_speed"] = _uniform((batch, m), *p.pedestrian_speed, generator)
    scene["walk_forward"] = torch.rand((batch, m), generator=generator) < 0.5
    scene["walk_waits"] = _uniform((batch, m, WAITS), *p.pedestrian_wait, generator)
    return TensorDict(scene, batch_size=[batch])
