"""Environments from a composed config: ``make_scenario`` (a highway-env gymnasium env),
``scenario_params`` (the validated scenario config), ``make_env`` (the TorchRL env of either
backend), for scripts, notebooks and workers."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import gymnasium as gym
from omegaconf import DictConfig, OmegaConf
from torchrl.data import Unbounded
from torchrl.envs import EnvBase, GymEnv, ParallelEnv, TransformedEnv
from torchrl.envs.gym_like import default_info_dict_reader

from bida.envs.convert.transform import SceneState
from bida.envs.core.config import ScenarioConfig, build_config
from bida.envs.core.info import INFO_KEYS
from bida.envs.core.registry import register_gym_ids, scenario_spec
from bida.envs.world.env import WorldEnv
from bida.errors import ConfigError, require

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


def scenario_params(cfg: DictConfig) -> ScenarioConfig:
    """The validated scenario config (``HighwayConfig`` / ``IntersectionConfig``) of a composed
    config's ``env`` and ``reward`` groups."""
    spec = scenario_spec(cfg.env.name)
    return build_config(spec.config, scenario_config(cfg.env, cfg.get("reward")))


def make_scenario(cfg: DictConfig) -> gym.Env:
    """The highway-env scenario of a composed config (``cfg.env``, ``cfg.reward``)."""
    register_gym_ids()
    spec = scenario_spec(cfg.env.name)
    return gym.make(spec.gym_id, config=scenario_config(cfg.env, cfg.get("reward")))


def make_gym_env(
    env_id: str, config: dict, seed: int | None = None, scene: bool = False
) -> EnvBase:
    """One scenario as a TorchRL ``GymEnv`` with the :data:`INFO_KEYS` read into the TensorDict
    (and with `scene`, its scene's world state under ``"scene"``: :class:`SceneState`)."""
    register_gym_ids()  # inside worker processes too
    env = GymEnv(env_id, config=config)
    spec = {key: Unbounded(shape=(), dtype=dtype) for key, dtype in INFO_KEYS.items()}
    env.set_info_dict_reader(default_info_dict_reader(list(INFO_KEYS), spec=spec))
    if seed is not None:
        env.set_seed(seed)
    return TransformedEnv(env, SceneState()) if scene else env


def make_env(
    cfg: DictConfig,
    num_envs: int = 1,
    seed: int | None = None,
    device: str = "cpu",
    scene: bool = False,
) -> EnvBase:
    """The TorchRL env of a composed config (``bida.config.compose``): ``cfg.env`` picks the
    scenario, ``cfg.reward`` its weights. With ``env.backend=highway_env``, ``num_envs > 1`` runs
    them in ``ParallelEnv`` workers; with ``env.backend=torch`` it is the world's batch size.
    `scene` adds each scene's world state under ``"scene"`` on either backend (what
    ``bida.search.module.SearchPolicy`` searches from)."""
    require(num_envs >= 1, "num_envs", f"must be >= 1, got {num_envs}")
    spec = scenario_spec(cfg.env.name)
    backend = cfg.env.get("backend", "highway_env")
    if backend == "torch":
        params = scenario_params(cfg)
        return WorldEnv(params, batch=num_envs, device=device, seed=seed or 0, scene=scene)
    if backend != "highway_env":
        raise ConfigError("env.backend", f"{backend!r} is not available for {spec.name}")
    config = scenario_config(cfg.env, cfg.get("reward"))
    factory = partial(make_gym_env, spec.gym_id, config, scene=scene)
    if num_envs == 1:
        return factory(seed=seed)
    env = ParallelEnv(num_envs, factory, mp_start_method="spawn")
    if seed is not None:
        env.set_seed(seed)
    return env
