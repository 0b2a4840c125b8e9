"""The search as a TorchRL policy (``SearchPolicy``) and a trained run as TorchRL modules, driven
by ``env.rollout`` and a ``Collector`` on both backends."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from bida.config import compose
from bida.deciders import make_search_policy
from bida.envs import make_env
from bida.envs.convert import load_scene
from bida.envs.core.registry import make_world
from bida.envs.make import scenario_params
from bida.rl import load_agent
from bida.search import search

SCENES = {"torch": 2, "highway_env": 1}


def search_setup(backend: str, method: str, extra: list[str]):
    cfg = compose([f"method={method}", f"env.backend={backend}", "search.simulations=16", *extra])
    env = make_env(cfg, num_envs=SCENES[backend], seed=7, scene=True)
    return env, make_search_policy(cfg, make_world(scenario_params(cfg), 1))


CASES = [
    ("torch", "mcts", ["env=highway", "env.vehicles_count=6"]),
    ("highway_env", "mcts", ["env=highway", "env.vehicles_count=6"]),
    ("torch", "bida", ["env=intersection", "env.vehicles_count=4"]),
    ("highway_env", "bida", ["env=intersection", "env.vehicles_count=4"]),
]


@pytest.mark.parametrize(("backend", "method", "extra"), CASES)
def test_the_search_policy_decides_in_env_rollout_from_the_scene_it_is_given(
    backend, method, extra, smoke_run
):
    if method == "bida":
        extra = [*extra, f"checkpoint={smoke_run}"]
    env, policy = search_setup(backend, method, extra)
    steps = env.rollout(3, policy, break_when_any_done=False)
    assert steps["action"].shape[-1] == policy.model.n_actions
    assert (steps["action"].sum(-1) == 1).all()
    assert (steps["search", "nodes"] > 1).all()
    assert (steps["search", "visits"].sum(-1) > 0).all()
    # the decisions are those of a search from the scene in the TensorDict, with the same seeds
    first = steps[..., 0]
    scenes = first["scene"].reshape(-1)
    seeds = policy.seed + torch.arange(scenes.batch_size[0])
    again = search(policy.model, policy.model.root(scenes), policy.config, policy.policy, seeds)
    taken = first["action"].reshape(-1, policy.model.n_actions).argmax(-1)
    assert torch.equal(again.action, taken)


@pytest.mark.parametrize("backend", ["torch", "highway_env"])
def test_the_scene_in_the_tensordict_is_the_simulated_one(backend):
    env, _ = search_setup(backend, "mcts", ["env=intersection", "env.vehicles_count=4"])
    out = env.rand_step(env.reset())
    scene = out["next", "scene"]
    if backend == "torch":
        expected = env.world.state
    else:
        world = make_world(env.base_env._env.unwrapped.params, 1)
        load_scene(world, env.base_env._env)
        expected = world.state[0]
    assert (scene["present"].sum() > 1).item()
    torch.testing.assert_close(scene["x"], expected["x"])
    torch.testing.assert_close(scene["speed"], expected["speed"])
    check_env_specs(env)  # the "scene" entry agrees with its spec at reset and step


@pytest.mark.parametrize("backend", ["torch", "highway_env"])
def test_the_search_policy_runs_in_a_collector(backend):
    env, policy = search_setup(backend, "mcts", ["env=highway", "env.vehicles_count=6"])
    collector = Collector(
        env, policy, frames_per_batch=4, total_frames=8, auto_register_policy_transforms=False
    )
    batches = list(collector)
    collector.shutdown()
    assert sum(b.numel() for b in batches) == 8
    for batch in batches:
        assert (batch["search", "nodes"] > 1).all()
        assert torch.isfinite(batch["next", "reward"]).all()


@pytest.mark.parametrize("backend", ["torch", "highway_env"])
def test_a_trained_actor_drives_env_rollout_as_it_is(backend, smoke_run):
    actor, value = load_agent(smoke_run, env="intersection")
    cfg = compose(["env=intersection", f"env.backend={backend}", "env.vehicles_count=4"])
    env = make_env(cfg, num_envs=SCENES[backend], seed=3)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        steps = env.rollout(4, actor, break_when_any_done=False)
    greedy = steps["logits"].argmax(-1)
    assert torch.equal(steps["action"].long().argmax(-1), greedy)
    state_value = value(steps.select("observation"))["state_value"]
    assert state_value.shape == (*steps.batch_size, 1) and torch.isfinite(state_value).all()
    sampled = TensorDict(observation=steps["observation"], batch_size=steps.batch_size)
    torch.manual_seed(0)
    with set_exploration_type(ExplorationType.RANDOM):
        assert actor(sampled)["action"].sum(-1).eq(1).all()
