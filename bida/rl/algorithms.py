"""The algorithm registry: name -> updater (all share one small interface).

An updater has ``policy`` (the collecting actor), ``frames_per_batch``, ``random_frames``,
``value_kind``, ``loss_keys``, ``update(batch) -> losses``, ``state_dict`` /
``load_state_dict`` and ``export()`` (plain policy / value modules, see :mod:`bida.rl.agent`).
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf
from torchrl.data import TensorSpec

from bida.rl.configs import PPOConfig, SACConfig, TRPOConfig
from bida.rl.networks import NetworkSpec
from bida.rl.ppo import PPO
from bida.rl.sac import SAC
from bida.rl.trpo import TRPO

ALGORITHMS = {"sac": (SAC, SACConfig), "ppo": (PPO, PPOConfig), "trpo": (TRPO, TRPOConfig)}


def make_algorithm(algo_cfg: DictConfig, spec: NetworkSpec, action_spec: TensorSpec):
    updater, schema = ALGORITHMS[algo_cfg.name]
    cfg = schema(**OmegaConf.to_container(algo_cfg, resolve=True))
    return updater(cfg, spec, action_spec)
