"""TorchRL wrapping of the scenarios: ``make_env(cfg)`` for scripts, notebooks and workers."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.data import Unbounded
from torchrl.envs import EnvBase, GymEnv, ParallelEnv
from torchrl.envs.gym_like import default_info_dict_reader

from bida.errors import ConfigError

INFO_KEYS: dict[str, torch.dtype] = {
    "crashed": torch.bool,
    "success": torch.bool,
    "timeout": torch.bool,
    "no_feasible_plan": torch.bool,
    "task_time": torch.float32,
    "invasive_actions": torch.int64,
    "min_distance": torch.float32,
    "episode_min_distance": torch.float32,
    "speed": torch.float32,
    "reward_success": torch.float32,
    "reward_safety": torch.float32,
    "reward_comfort": torch.float32,
    "reward_efficiency": torch.float32,
    "reward_interaction": torch.float32,
}
"""Per-step info fields carried into the TensorDict (``next`` entries), with their dtypes."""

HYDRA_ONLY_KEYS = ("name", "backend")


def scenario_config(
    env_cfg: Mapping[str, Any], reward_cfg: Mapping[str, Any] | None = None
) -> dict:
    """The gymnasium ``config`` dict for a composed ``env`` (+ ``reward``) group."""
    config = _plain(env_cfg)
    for key in HYDRA_ONLY_KEYS:
        config.pop(key, None)
    if reward_cfg is not None:
        config["reward"] = _plain(reward_cfg)
    return config


def _plain(cfg: Mapping[str, Any]) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg)


def make_gym_env(env_id: str, config: dict, seed: int | None = None) -> GymEnv:
    """One scenario as a TorchRL ``GymEnv`` with the :data:`INFO_KEYS` read into the TensorDict."""
    import bida.envs  # noqa: F401  (registers the ids inside worker processes)

    env = GymEnv(env_id, config=config)
    spec = {key: Unbounded(shape=(), dtype=dtype) for key, dtype in INFO_KEYS.items()}
    env.set_info_dict_reader(default_info_dict_reader(list(INFO_KEYS), spec=spec))
    if seed is not None:
        env.set_seed(seed)
    return env


def make_env(
    cfg: DictConfig, num_envs: int = 1, seed: int | None = None, device: str = "cpu"
) -> EnvBase:
    """The TorchRL env of a composed config (``bida.config.compose``): ``cfg.env`` picks the
    scenario, ``cfg.reward`` its weights. With ``env.backend=highway_env``, ``num_envs > 1`` runs
    them in ``ParallelEnv`` workers; with ``env.backend=torch`` it is the world's batch size."""
    from bida.envs import SCENARIOS

    name = cfg.env.name
    if name not in SCENARIOS:
        raise ConfigError(
            "env.name", f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})"
        )
    backend = cfg.env.get("backend", "highway_env")
    config = scenario_config(cfg.env, cfg.get("reward"))
    if backend == "torch":
        from bida.envs.world.torchrl_env import WorldEnv

        params = scenario_params(name, config)
        return WorldEnv(params, batch=num_envs, device=device, seed=seed or 0)
    if backend != "highway_env":
        raise ConfigError("env.backend", f"{backend!r} is not available for {name}")
    factory = partial(make_gym_env, SCENARIOS[name], config)
    if num_envs == 1:
        return factory(seed=seed)
    env = ParallelEnv(num_envs, factory, mp_start_method="spawn")
    if seed is not None:
        env.set_seed(seed)
    return env


def scenario_params(name: str, config: dict):
    """The validated scenario config (``HighwayConfig`` / ``IntersectionConfig``) of a
    gymnasium ``config`` dict."""
    from bida.envs.highway import HighwayConfig
    from bida.envs.intersection import IntersectionConfig
    from bida.envs.scenario import build_config

    return build_config(
        {"highway": HighwayConfig, "intersection": IntersectionConfig}[name], config
    )
