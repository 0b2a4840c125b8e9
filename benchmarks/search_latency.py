"""Decision latency and batched throughput of the search (``bida`` and ``mcts``), one run.

Peer: one highway-env decision step on the same scenario, measured in this run; every figure
is also printed as a ratio to it. Networks: an untrained PolicyNet / StateValueNet of the
default hidden sizes (timing only). The network share is the time spent in their forward
passes (``bida``).

    python benchmarks/search_latency.py [--vehicles 20] [--decisions 20] [--batch 256]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import bida.envs  # noqa: F401
from bida.envs.highway import HighwayConfig
from bida.envs.world.highway import HighwayWorld, load_scene
from bida.rl.agent import PolicyNet, StateValueNet
from bida.rl.configs import AlgoConfig
from bida.rl.networks import NetworkSpec
from bida.search import HighwayModel, SearchConfig, search


class Timed:
    """A network whose forward passes are timed."""

    def __init__(self, net: torch.nn.Module) -> None:
        self.net, self.seconds = net, 0.0

    def __call__(self, observation: torch.Tensor) -> torch.Tensor:
        start = time.perf_counter()
        out = self.net(observation)
        self.seconds += time.perf_counter() - start
        return out


def highway_env_step(vehicles: int, steps: int) -> tuple[float, object]:
    """Seconds per highway-env decision step (random meta-actions), and the env after reset."""
    env = gym.make("bida/highway-v0", config={"vehicles_count": vehicles})
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(5)))
        if terminated or truncated:
            env.reset()
    seconds = (time.perf_counter() - start) / steps
    env.reset(seed=0)
    return seconds, env


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--reference-steps", type=int, default=50)
    parser.add_argument("--decisions", type=int, default=20)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--simulations", type=int, default=100)
    parser.add_argument("--hidden", type=int, nargs="+", default=AlgoConfig().hidden_sizes)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    peer, env = highway_env_step(args.vehicles, args.reference_steps)
    print(f"highway-env, {args.vehicles} SVs: {peer * 1e3:.1f} ms per decision step (peer)")
    params = HighwayConfig(vehicles_count=args.vehicles)
    single = HighwayWorld(params, batch=1)
    load_scene(single, env)
    batched = HighwayWorld(params, batch=args.batch, seed=1)
    for method in ("bida", "mcts"):
        config = SearchConfig(method=method, simulations=args.simulations)
        model = HighwayModel(params, dt=config.model_dt)
        root = model.root(single)
        spec = NetworkSpec(
            tuple(model.observe(root).shape[1:]), model.n_actions, tuple(args.hidden)
        )
        policy, value = Timed(PolicyNet(spec).eval()), Timed(StateValueNet(spec).eval())
        search(model, root, config, policy, value)  # warm-up
        policy.seconds = value.seconds = 0.0
        latencies = []
        for decision in range(args.decisions):
            start = time.perf_counter()
            search(model, root, config, policy, value, seed=decision)
            latencies.append(time.perf_counter() - start)
        p50, p99 = np.percentile(latencies, [50, 99])
        share = (policy.seconds + value.seconds) / sum(latencies)
        print(
            f"{method}: one root, {args.simulations} simulations: p50 {p50 * 1e3:.1f} ms, "
            f"p99 {p99 * 1e3:.1f} ms = {p50 / peer:.1f} highway-env steps; "
            f"network share {share:.0%}"
        )
        roots = model.root(batched)
        policy.seconds = value.seconds = 0.0
        start = time.perf_counter()
        search(model, roots, config, policy, value)
        seconds = time.perf_counter() - start
        rate = args.batch * args.simulations / seconds
        print(
            f"{method}: B={args.batch}: {rate:,.0f} simulations/s "
            f"({rate * peer:.1f} simulations per highway-env step); "
            f"network share {(policy.seconds + value.seconds) / seconds:.0%}"
        )


if __name__ == "__main__":
    main()
