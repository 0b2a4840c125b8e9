"""Decision latency and batched throughput of the search (``bida`` and ``mcts``), one run.

Peer: one highway-env decision step on the same scenario (``--env``), measured in this run;
every figure is also given as a ratio to it. The one-root search starts from that env's scene
(copied into the batched world); the batched search from ``--batch`` scenes of the world.
Networks: an untrained PolicyNet / StateValueNet of the default hidden sizes (timing only); the
network share is the time spent in their forward passes (``bida``).

    python benchmarks/search_latency.py [--env highway|intersection] [--model cv|interactive]
        [--decisions 20] [--any-lane-change] [--compile]

``--compile``: each method also with ``search.compile`` (torch.compile), after the eager runs,
with the compile's seconds (the first search) and the compiled / eager speed-up of this run.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np
import torch

import bida.envs  # noqa: F401
from bida.envs.convert import scene_world
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.core.registry import make_world
from bida.envs.world.base import World
from bida.rl.agent import Agent, PolicyNet, StateValueNet
from bida.rl.configs import AlgoConfig
from bida.rl.networks import NetworkSpec
from bida.search import SearchConfig, make_model, make_policy, module_prior, module_value, search
from bida.search.config import Prediction

SCENARIOS = {
    "highway": ("bida/highway-v0", HighwayConfig),
    "intersection": ("bida/t-intersection-v0", IntersectionConfig),
}


class Timed:
    """A network whose forward passes are timed."""

    def __init__(self, net: torch.nn.Module) -> None:
        self.net, self.seconds = net, 0.0

    def __call__(self, observation: torch.Tensor) -> torch.Tensor:
        start = time.perf_counter()
        out = self.net(observation)
        self.seconds += time.perf_counter() - start
        return out


def distinct_states(tree) -> int:
    """Distinct model states among the nodes one search added to root 0 (rounded to 1e-6)."""
    size = int(tree.n_nodes[0])
    states = tree.states[0, 1:size]
    columns = [v.reshape(size - 1, -1).double() for v in states.values(True, True)]
    rows = torch.round(torch.cat(columns, -1) * 1e6)
    return int(torch.unique(rows, dim=0).shape[0])


def env_step(env_id: str, vehicles: int, steps: int) -> tuple[float, gym.Env]:
    """Seconds per highway-env decision step (random meta-actions), and the env after reset."""
    env = gym.make(env_id, config={"vehicles_count": vehicles})
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
        if terminated or truncated:
            env.reset()
    seconds = (time.perf_counter() - start) / steps
    env.reset(seed=0)
    return seconds, env


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=sorted(SCENARIOS), default="highway")
    parser.add_argument("--vehicles", type=int, help="default: the scenario's")
    parser.add_argument("--reference-steps", type=int, default=50)
    parser.add_argument("--decisions", type=int, default=20)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--simulations", type=int)
    parser.add_argument("--parallel", type=int)
    parser.add_argument("--hidden", type=int, nargs="+", default=AlgoConfig().hidden_sizes)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--model", choices=[p.value for p in Prediction], default="cv")
    parser.add_argument(
        "--any-lane-change",
        action="store_true",
        help="highway: without search.safe_lane_changes (the paper's search)",
    )
    parser.add_argument(
        "--compile", action="store_true", help="each method with search.compile as well"
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    env_id, config_class = SCENARIOS[args.env]
    vehicles = args.vehicles or config_class().vehicles_count
    params = config_class(vehicles_count=vehicles)
    peer, env = env_step(env_id, vehicles, args.reference_steps)
    print(f"highway-env {args.env}, {vehicles} SVs: {peer * 1e3:.1f} ms per decision step (peer)")
    single = scene_world(env)
    batched = make_world(params, args.batch, seed=1)
    overrides = {"simulations": args.simulations, "parallel": args.parallel}
    config = SearchConfig(
        model=args.model,
        safe_lane_changes=not args.any_lane_change,
        **{key: value for key, value in overrides.items() if value},
    )
    print(
        f"search: {config.simulations} simulations, waves of {config.parallel}, "
        f"dt {config.model_dt} s, model {config.model}, root {config.root}, "
        f"safe lane changes {config.safe_lane_changes}"
    )
    for method in ("bida", "mcts"):
        eager = None
        for compiled in (False, True) if args.compile else (False,):
            figures = measure(method, replace(config, compile=compiled), single, batched, args)
            label = f"{method}{' compiled' if compiled else ''}"
            report(label, figures, peer, config.simulations, args.batch)
            if compiled:
                print(
                    f"{label}: compile {figures.compile_seconds:.0f} s; speed-up over eager: "
                    f"one root {eager.p50 / figures.p50:.2f}x, "
                    f"B={args.batch} {figures.rate / eager.rate:.2f}x"
                )
            eager = figures


@dataclass
class Figures:
    """One method's figures in one setting: seconds, shares, counts, simulations/s."""

    p50: float
    p99: float
    share: float
    distinct: list[int]
    rate: float
    batch_share: float
    compile_seconds: float


def measure(
    method: str, config: SearchConfig, single: World, batched: World, args: argparse.Namespace
) -> Figures:
    """One method's one-root latencies and batched throughput (after a warm-up search of each,
    which compiles under ``config.compile``)."""
    model = make_model(
        single, config.model_dt, config.model, config.lane_change_braking, config.compile
    )
    root = model.root(single)
    obs_shape = tuple(model.observe(root.context, root.state[:, None]).shape[2:])
    spec = NetworkSpec(obs_shape, model.n_actions, tuple(args.hidden))
    agent = Agent.from_networks(PolicyNet(spec).eval(), StateValueNet(spec).eval())
    policy, value = Timed(module_prior(agent.actor)), Timed(module_value(agent.value))
    rule = make_policy(method, config, policy, value)
    roots = make_model(batched, config.model_dt, config.model, config.lane_change_braking).root(
        batched
    )
    start = time.perf_counter()
    search(model, root, config, rule)  # warm-up (and compile)
    search(model, roots, config, rule)
    compile_seconds = time.perf_counter() - start
    policy.seconds = value.seconds = 0.0
    latencies, distinct = [], []
    for decision in range(args.decisions):
        start = time.perf_counter()
        result = search(model, root, config, rule, seed=decision)
        latencies.append(time.perf_counter() - start)
        distinct.append(distinct_states(result.tree))
    p50, p99 = np.percentile(latencies, [50, 99])
    share = (policy.seconds + value.seconds) / sum(latencies)
    policy.seconds = value.seconds = 0.0
    start = time.perf_counter()
    tree = search(model, roots, config, rule).tree
    seconds = time.perf_counter() - start
    rate = float((tree.n_nodes - 1).sum()) / seconds
    batch_share = (policy.seconds + value.seconds) / seconds
    return Figures(p50, p99, share, distinct, rate, batch_share, compile_seconds)


def report(label: str, f: Figures, peer: float, simulations: int, batch: int) -> None:
    print(
        f"{label}: one root: p50 {f.p50 * 1e3:.1f} ms, p99 {f.p99 * 1e3:.1f} ms "
        f"= {f.p50 / peer:.2f} highway-env steps; network share {f.share:.0%}; "
        f"distinct new node states per decision: mean {np.mean(f.distinct):.1f}, "
        f"min {min(f.distinct)} of {simulations}"
    )
    print(
        f"{label}: B={batch}: {f.rate:,.0f} simulations/s "
        f"({f.rate * peer:,.0f} simulations per highway-env step); "
        f"network share {f.batch_share:.0%}"
    )


if __name__ == "__main__":
    main()
