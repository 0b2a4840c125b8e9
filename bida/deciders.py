"""The decision-makers ``bida.evaluate`` runs (``method=``), on highway-env or the batched world.

Each picks a meta-action from the same observation (and, for the search and the rule driver,
the scene itself):

* ``bida``: the tree search with the trained policy as prior and value network at the leaves;
* ``mcts``: the same tree and model with UCB1, a uniform prior and random rollouts;
* ``sac``: the trained policy alone, greedy (the paper's SAC baseline with a SAC checkpoint);
* ``rule``: MOBIL on the highway, IDM + gap acceptance at the T;
* ``random``: uniform meta-actions.

On highway-env a decider maps ``(env, observation) -> int``; on the batched world
``(world, observation [B]) -> actions [B]``. The search reads a highway-env scene through
``load_scene`` into a one-scene world; the rule driver reads a world scene through
``write_scene`` into a highway-env scenario.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace

import gymnasium as gym
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict

from bida.baselines.rule import RuleConfig, RuleDriver, take_over
from bida.config import shipped_variant
from bida.envs.convert import acting_params, load_scene, write_scene
from bida.envs.core.registry import make_world
from bida.envs.make import make_scenario
from bida.envs.scenarios.traffic import SurroundingVehicle
from bida.envs.world.base import World
from bida.errors import ConfigError
from bida.rl import load_agent, training_gamma, training_reward
from bida.rl.pretrained import networks_run
from bida.search import (
    ROOT_SEED_KEY,
    SearchConfig,
    SearchPolicy,
    SearchResult,
    make_model,
    make_policy,
    module_prior,
    module_value,
)

Decider = Callable[[gym.Env, np.ndarray], int]
BatchedDecider = Callable[[World, torch.Tensor], torch.Tensor]
EPISODE_DECISIONS = 100_003
"""A scene search's root seeds run from the episode's seed x this, one per decision (more than
any episode has)."""

log = logging.getLogger(__name__)


def make_decider(cfg: DictConfig) -> Decider:
    """``cfg.method`` deciding in a highway-env scenario."""
    if cfg.method in ("bida", "mcts"):
        return SceneSearch(cfg)
    if cfg.method == "rule":
        rule = RuleConfig(**OmegaConf.to_container(cfg.rule))
        if rule.direct:
            return _direct_rule_driver
        driver = RuleDriver(rule)
        return lambda env, obs: driver(env)
    if cfg.method == "random":
        rng = np.random.default_rng(cfg.eval.seed)
        return lambda env, obs: int(rng.integers(env.action_space.n))
    if cfg.method == "sac":
        greedy = _greedy_policy(cfg)
        return lambda env, obs: int(greedy(torch.as_tensor(obs)))
    raise ConfigError("method", f"no decision-maker {cfg.method!r}")


def make_batched_decider(cfg: DictConfig, world: World) -> BatchedDecider:
    """``cfg.method`` deciding for every scene of a batched world at once."""
    if cfg.method in ("bida", "mcts"):
        return WorldSearch(cfg, world)
    if cfg.method == "random":
        generator = torch.Generator().manual_seed(cfg.eval.seed)
        return lambda w, obs: torch.randint(w.n_actions, (w.batch,), generator=generator)
    if cfg.method == "sac":
        greedy = _greedy_policy(cfg)
        return lambda w, obs: greedy(obs)
    if cfg.method == "rule":
        return _rule_on_world(cfg)
    raise ConfigError("method", f"no decision-maker {cfg.method!r}")


def _greedy_policy(cfg: DictConfig) -> Callable[[torch.Tensor], torch.Tensor]:
    """The SAC run's actor, greedy: observation ``[..., K + 1, F]`` -> action index ``[...]``."""
    run = networks_run(cfg.checkpoint, cfg.env.name, shipped_variant(cfg))
    actor, _ = load_agent(run, env=cfg.env.name, algo="sac")
    probabilities = module_prior(actor)
    return lambda observation: probabilities(observation).argmax(-1)


def _direct_rule_driver(env: gym.Env, obs: np.ndarray) -> int:
    """Hand a fresh episode's ego to highway-env's IDM / MOBIL; the returned action is ignored."""
    if not isinstance(env.unwrapped.vehicle, SurroundingVehicle):
        take_over(env)
    return 0


def _rule_on_world(cfg: DictConfig) -> BatchedDecider:
    """The rule driver reads highway-env scenes: each world scene is written into one first."""
    rule = RuleConfig(**OmegaConf.to_container(cfg.rule))
    if rule.direct:
        raise ConfigError("rule.direct", "the direct rule driver runs on highway_env only")
    driver = RuleDriver(rule)
    env = make_scenario(cfg)
    env.reset(seed=cfg.eval.seed)

    def decide(world: World, obs: torch.Tensor) -> torch.Tensor:
        actions = []
        for index in range(world.batch):
            write_scene(world, env, index)
            actions.append(driver(env))
        return torch.tensor(actions)

    return decide


def make_search_policy(cfg: DictConfig, world: World) -> SearchPolicy:
    """``method=bida|mcts`` as a TorchRL policy over scenes shaped like `world`'s (its
    scenario and size of scene); ``bida`` queries the run's actor and value operator."""
    config = SearchConfig(**OmegaConf.to_container(cfg.search))
    networks = ()
    if cfg.method == "bida":
        run = networks_run(cfg.checkpoint, cfg.env.name, shipped_variant(cfg))
        actor, value = load_agent(run, env=cfg.env.name)
        networks = (module_prior(actor), module_value(value))
        if config.gamma is None:
            config = replace(config, gamma=training_gamma(run))
        _warn_of_another_reward(run, cfg.reward)
    policy = make_policy(cfg.method, config, *networks)
    model = make_model(
        world, config.model_dt, config.model, config.lane_change_braking, config.compile
    )
    return SearchPolicy(model, config, policy, seed=int(cfg.eval.seed) * 1000)


class WorldSearch:
    """``bida`` / ``mcts`` on the scenes of a batched world: the search policy on its state.
    Scene ``i`` is episode ``cfg.eval.seed + i`` (as :func:`~bida.envs.core.registry.
    seeded_world` draws it), and its roots are seeded by that episode's seed and the decision's
    index as a scene search's are, so an episode's decisions do not depend on the batch it runs
    in. It searches in float32 whatever the world's dtype (a closed loop's world runs in
    float64, as highway-env), so its trees are those of the same scene on highway-env."""

    def __init__(self, cfg: DictConfig, world: World) -> None:
        float32 = world.dtype == torch.float32
        template = world if float32 else make_world(world.p, world.batch, device=world.device)
        self.module = make_search_policy(cfg, template)
        episodes = torch.arange(world.batch, device=world.device) + int(cfg.eval.seed)
        self.first_root_seeds = episodes * EPISODE_DECISIONS

    @property
    def last(self) -> SearchResult | None:
        return self.module.last

    def __call__(self, world: World, obs: torch.Tensor) -> torch.Tensor:
        decision = torch.round(world.state["time"] * world.p.policy_frequency).long()
        scenes = TensorDict(
            {
                "observation": obs,
                "scene": world.state.apply(_single),
                ROOT_SEED_KEY: self.first_root_seeds + decision,
            },
            batch_size=[world.batch],
        )
        return self.module(scenes)["action"].argmax(-1)


def _single(t: torch.Tensor) -> torch.Tensor:
    """`t` in float32 if it is a float tensor."""
    return t.float() if t.is_floating_point() else t


def _warn_of_another_reward(run, reward: DictConfig) -> None:
    """Log each ``reward.*`` value that differs from the one the networks of `run` were trained
    under: the search's rewards and the value network's leaf values are then in other units
    (deliberate for an evaluation-time reweighting, a slip otherwise)."""
    trained = training_reward(run) or {}
    for key, value in trained.items():
        if key in reward and float(reward[key]) != value:
            log.warning(
                "the networks of %s were trained with reward.%s=%s; this search uses %s, so its "
                "rewards and the networks' values are in other units",
                run,
                key,
                value,
                reward[key],
            )


class SceneSearch:
    """``bida`` / ``mcts`` in a highway-env scenario: its scene is read into a one-scene world,
    whose state the search policy decides from. Each root's seed is the episode's seed and the
    decision's index in it, so an episode's decisions are the same whether it runs alone, after
    other episodes or in a resumed evaluation."""

    def __init__(self, cfg: DictConfig) -> None:
        self.cfg = cfg
        self.world: World | None = None  # built from the first scene's parameters
        self.module: SearchPolicy | None = None

    @property
    def last(self) -> SearchResult | None:
        return None if self.module is None else self.module.last

    def __call__(self, env: gym.Env, obs: np.ndarray) -> int:
        if self.world is None:
            self.world = make_world(acting_params(env), 1)  # the MDP its ego acts in
            self.module = make_search_policy(self.cfg, self.world)
        load_scene(self.world, env)
        u = env.unwrapped
        decision = round(u.time * u.config["policy_frequency"])
        seed = torch.tensor(u.np_random_seed * EPISODE_DECISIONS + decision)
        scene = TensorDict(
            {"observation": torch.as_tensor(obs), "scene": self.world.state[0], ROOT_SEED_KEY: seed}
        )
        return int(self.module(scene)["action"].argmax(-1))
