"""The episode so far (clocks, last controls, outcome, who brakes hard) between a highway-env
scenario and one scene of a batched world; the scene converters of both scenarios use it."""

from __future__ import annotations

import torch
from tensordict import TensorDict


def load_episode(fresh: TensorDict, env, vehicles: list) -> None:
    """The episode so far of a highway-env scenario (``env.unwrapped``) into a fresh one-scene
    state: clocks, the ego's speed index and last controls, outcome, invasive-action count and
    who brakes hard now (`vehicles` in the state's column order)."""
    u = env.unwrapped
    episode = u.episode
    fresh["speed_index"] = int(u.vehicle.speed_index)
    fresh["time"], fresh["sim_time"] = float(u.time), float(u.sim_time)
    fresh["success"], fresh["task_time"] = bool(episode.success), float(episode.task_time)
    fresh["invasive_actions"] = int(episode.invasive_actions)
    fresh["collision"] = torch.tensor(episode.collision, dtype=torch.long)
    fresh["episode_min_distance"] = float(episode.min_distance)
    fresh["last_controls"] = torch.tensor(u.last_controls, dtype=fresh["last_controls"].dtype)
    hard = u.hard_braking
    braking = torch.tensor([id(v) in hard for v in vehicles], dtype=torch.bool)
    fresh["hard_braking"][: len(vehicles)] = braking


def write_episode(state: TensorDict, env) -> None:
    """The clocks, speed index and last controls of one world scene into a highway-env
    scenario (``env.unwrapped``), so its next decision is rewarded as the world's would be."""
    u = env.unwrapped
    u.vehicle.speed_index = int(state["speed_index"])
    u.time, u.sim_time = float(state["time"]), float(state["sim_time"])
    u.last_controls = tuple(float(c) for c in state["last_controls"])
