"""The episode so far (clocks, last controls, outcome, who brakes hard) between a highway-env
scenario and one scene of a batched world; the scene converters of both scenarios use it."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def load_episode(fresh: TensorDict, env, vehicles: list, walkers: list = ()) -> None:
    """The episode so far of a highway-env scenario (``env.unwrapped``) into a fresh one-scene
    state: clocks, the ego's speed index and last controls, outcome, the invasive-action counts
    and who is forced now or was counted in which manoeuvre (`vehicles` and `walkers` in the
    state's column order)."""
    u = env.unwrapped
    episode = u.episode
    fresh["speed_index"] = int(u.vehicle.speed_index)
    fresh["time"], fresh["sim_time"] = float(u.time), float(u.sim_time)
    fresh["success"], fresh["task_time"] = bool(episode.success), float(episode.task_time)
    fresh["invasive"] = torch.tensor(episode.invasive, dtype=torch.long)
    fresh["hard_braking_onsets"] = int(episode.hard_braking_onsets)
    fresh["manoeuvre_key"], fresh["manoeuvre"] = int(u.manoeuvre_key), int(u.manoeuvre)
    fresh["manoeuvre_start"] = float(u.manoeuvre_start)
    fresh["collision"] = torch.tensor(episode.collision, dtype=torch.long)
    fresh["episode_min_distance"] = float(episode.min_distance)
    fresh["last_controls"] = torch.tensor(u.last_controls, dtype=fresh["last_controls"].dtype)
    hard = u.hard_braking
    braking = torch.tensor([id(v) in hard for v in vehicles], dtype=torch.bool)
    fresh["hard_braking"][: len(vehicles)] = braking
    n = fresh["hard_braking"].shape[-1]
    for offset, users in ((0, vehicles), (n, walkers)):
        ids = [id(user) for user in users]
        columns = slice(offset, offset + len(ids))
        fresh["forced"][columns] = torch.tensor([i in u.forced for i in ids], dtype=torch.bool)
        counted = [u.counted_in.get(i, 0) for i in ids]
        fresh["counted_in"][columns] = torch.tensor(counted, dtype=torch.long)


def write_episode(state: TensorDict, env) -> None:
    """The clocks, speed index and last controls of one world scene into a highway-env
    scenario (``env.unwrapped``), so its next decision is rewarded as the world's would be."""
    u = env.unwrapped
    u.vehicle.speed_index = int(state["speed_index"])
    u.time, u.sim_time = float(state["time"]), float(state["sim_time"])
    u.last_controls = tuple(float(c) for c in state["last_controls"])
