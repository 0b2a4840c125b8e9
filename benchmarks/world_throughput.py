"""Decision steps/s of the batched torch highway against highway-env, same scenario, one run.

highway-env (``bida/highway-v0``, random meta-actions) is the peer; the batched world runs the
same scenario and density at B = 1, 64, 1024 (and the cost growth with 10 / 20 / 30 vehicles at
the largest B). Each figure is printed as a ratio to the peer measured in this run.

    python benchmarks/world_throughput.py [--vehicles 20] [--reference-steps 200] [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import bida.envs  # noqa: F401
from bida.envs.highway import HighwayConfig
from bida.envs.world.highway import HighwayWorld


def highway_env_rate(vehicles: int, steps: int) -> float:
    env = gym.make("bida/highway-v0", config={"vehicles_count": vehicles})
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(5)))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def world_rate(vehicles: int, batch: int, decisions: int, device: str) -> float:
    world = HighwayWorld(HighwayConfig(vehicles_count=vehicles), batch, device=device)
    actions = torch.randint(5, (decisions + 1, batch), generator=torch.Generator().manual_seed(0))
    world.step(actions[0].to(device))
    if device != "cpu":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for action in actions[1:]:
        out = world.step(action.to(device))
        world.reset(out["terminated"] | out["truncated"])
    if device != "cpu":
        torch.cuda.synchronize()
    return batch * decisions / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--reference-steps", type=int, default=200)
    parser.add_argument("--decisions", type=int, default=10)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024])
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(max(torch.get_num_threads(), 1))
    peer = highway_env_rate(args.vehicles, args.reference_steps)
    print(f"highway-env, {args.vehicles} SVs: {peer:.1f} decision steps/s (peer)")
    best = 0.0
    for batch in args.batches:
        rate = world_rate(args.vehicles, batch, args.decisions, args.device)
        best = max(best, rate / peer)
        print(f"batched world B={batch:5d}: {rate:9.1f} steps/s = {rate / peer:7.1f}x highway-env")
    print(f"best: {best:.1f}x")
    largest = max(args.batches)
    for vehicles in (10, 20, 30):
        rate = world_rate(vehicles, largest, args.decisions, args.device)
        print(f"  {vehicles} SVs, B={largest}: {rate:9.1f} steps/s")


if __name__ == "__main__":
    main()
