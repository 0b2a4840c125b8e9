"""Initial scenes of the highway, sampled as tensors: one definition for highway-env and the
batched world (a highway-env reset draws a batch of one).

Each surrounding vehicle gets a desired speed U(sv_speed), a lane and a position in the spawn
window around the ego, at least ``spawn_gap + spawn_headway * max(speed, other's speed)`` from
every vehicle already placed in its lane; where 50 draws all fail, the window grows 20 m ahead.
The ego's target lane is uniform among the lanes ``target_lane_distance`` away.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from bida.envs.scenario import KMH
from bida.envs.world.models import MODEL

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
