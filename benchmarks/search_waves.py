"""Where a search's work goes: new nodes per wave and aten calls per one-root decision (1 thread,
100 simulations, untrained networks, the scene of a highway-env reset), and how close the wave
search is to the sequential one (``parallel=1``) on world scenes with the shipped networks.
Counts, not times: they do not depend on the machine's load.

    python benchmarks/search_waves.py [--env highway|intersection] [--model cv|interactive]
"""

from __future__ import annotations

import argparse
import collections
import importlib

import gymnasium as gym
import torch
from torch.utils._python_dispatch import TorchDispatchMode

import bida.envs  # noqa: F401
from bida.envs.convert import scene_world
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.registry import make_world
from bida.rl.agent import Agent, PolicyNet, StateValueNet, load_agent
from bida.rl.networks import NetworkSpec
from bida.rl.pretrained import shipped_run
from bida.search import SearchConfig, make_model, make_policy, module_prior, module_value, search

SCENARIOS = {
    "highway": ("bida/highway-v0", HighwayConfig),
    "intersection": ("bida/t-intersection-v0", IntersectionConfig),
}
search_module = importlib.import_module("bida.search.search")


class CountCalls(TorchDispatchMode):
    """Counts the aten calls dispatched inside it."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.calls += 1
        return func(*args, **(kwargs or {}))


def nodes_per_wave(model, root, config, rule, seed: int) -> list[int]:
    """The new nodes each wave of one search added to root 0."""
    wave, added = search_module._Run.wave, []

    def counted(run, index):
        before = int(run.t["n_nodes"][0])
        out = wave(run, index)
        added.append(int(run.t["n_nodes"][0]) - before)
        return out

    search_module._Run.wave = counted
    try:
        search(model, root, config, rule, seed=seed)
    finally:
        search_module._Run.wave = wave
    return added


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=sorted(SCENARIOS), default="highway")
    parser.add_argument("--model", choices=["cv", "interactive"], default="cv")
    parser.add_argument("--scenes", type=int, default=48)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env_id, config_class = SCENARIOS[args.env]
    env = gym.make(env_id)
    env.reset(seed=0)
    single = scene_world(env)
    config = SearchConfig(model=args.model)
    model = make_model(single, config.model_dt, config.model, config.lane_change_braking)
    root = model.root(single)
    obs_shape = tuple(model.observe(root.context, root.state[:, None]).shape[2:])
    torch.manual_seed(0)
    spec = NetworkSpec(obs_shape, model.n_actions, (256, 256))
    agent = Agent.from_networks(PolicyNet(spec).eval(), StateValueNet(spec).eval())
    rule = make_policy("bida", config, module_prior(agent.actor), module_value(agent.value))
    for seed in range(3):
        print(f"{args.env} {args.model}, seed {seed}: new nodes per wave", end=" ")
        print(nodes_per_wave(model, root, config, rule, seed))
    search(model, root, config, rule)  # warm-up
    with CountCalls() as counter:
        search(model, root, config, rule, seed=1)
    print(f"aten calls per one-root decision: {counter.calls}")

    world = make_world(config_class(), args.scenes, seed=123)
    actor, value = load_agent(shipped_run(args.env), env=args.env)
    shares = collections.OrderedDict()
    for parallel in (1, config.parallel):
        wave_config = SearchConfig(model=args.model, parallel=parallel, gamma=0.95)
        wave_model = make_model(
            world, wave_config.model_dt, wave_config.model, wave_config.lane_change_braking
        )
        wave_rule = make_policy("bida", wave_config, module_prior(actor), module_value(value))
        result = search(wave_model, wave_model.root(world), wave_config, wave_rule, seed=7)
        visits = result.tree.child_visits[:, 0]
        shares[parallel] = (result.action, visits / visits.sum(-1, keepdim=True))
    (sequential, seq_share), (waves, wave_share) = shares.values()
    agree = float((sequential == waves).float().mean())
    l1 = float((seq_share - wave_share).abs().sum(-1).mean())
    print(
        f"against the sequential search on {args.scenes} world scenes (shipped networks): "
        f"decisions agree {agree:.2f}, root visit shares differ by L1 {l1:.3f}"
    )


if __name__ == "__main__":
    main()
