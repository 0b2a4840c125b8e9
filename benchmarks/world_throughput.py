"""Decision steps/s of a batched torch world against highway-env, same scenario, one run.

highway-env (``bida/highway-v0`` or ``bida/t-intersection-v0``, random meta-actions) is the
peer; the batched world runs the same scenario and density at B = 1, 64, 1024, 4096, stepped
directly (``world.step``) and through the path training and users take (``WorldEnv.rollout``,
TorchRL's partial resets, random one-hot actions from the action spec), and the cost growth with
the number of vehicles at the largest B. Each figure is printed as a ratio to the peer measured
in this run.

    python benchmarks/world_throughput.py [--env highway|intersection] [--vehicles 20]
        [--reference-steps 200] [--device cpu]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from bida.envs import SCENARIOS
from bida.envs.core.config import HighwayConfig, IntersectionConfig
from bida.envs.world.env import WorldEnv
from bida.envs.world.highway import HighwayWorld
from bida.envs.world.intersection import IntersectionWorld

WORLDS = {
    "highway": (HighwayConfig, HighwayWorld, 5, (10, 20, 30)),
    "intersection": (IntersectionConfig, IntersectionWorld, 3, (6, 8, 10)),
}


def highway_env_rate(scenario: str, vehicles: int, steps: int) -> float:
    actions = WORLDS[scenario][2]
    env = gym.make(SCENARIOS[scenario].gym_id, config={"vehicles_count": vehicles})
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(actions)))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def world_rate(scenario: str, vehicles: int, batch: int, decisions: int, device: str) -> float:
    config, world_class, count, _ = WORLDS[scenario]
    world = world_class(config(vehicles_count=vehicles), batch, device=device)
    generator = torch.Generator().manual_seed(0)
    actions = torch.randint(count, (decisions + 1, batch), generator=generator)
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


def env_rate(scenario: str, vehicles: int, batch: int, decisions: int, device: str) -> float:
    """Decision steps/s of ``WorldEnv.rollout`` (random actions), partial resets included."""
    env = WorldEnv(WORLDS[scenario][0](vehicles_count=vehicles), batch, device=device)
    env.rollout(1, break_when_any_done=False)
    if device != "cpu":
        torch.cuda.synchronize()
    start = time.perf_counter()
    env.rollout(decisions, break_when_any_done=False)
    if device != "cpu":
        torch.cuda.synchronize()
    return batch * decisions / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env", choices=sorted(WORLDS), default="highway")
    parser.add_argument("--vehicles", type=int, default=None, help="default: the middle density")
    parser.add_argument("--reference-steps", type=int, default=200)
    parser.add_argument("--decisions", type=int, default=10)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096])
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(max(torch.get_num_threads(), 1))
    densities = WORLDS[args.env][3]
    vehicles = args.vehicles or densities[1]
    peer = highway_env_rate(args.env, vehicles, args.reference_steps)
    print(f"highway-env {args.env}, {vehicles} SVs: {peer:.1f} decision steps/s (peer)")
    best = {"world.step": 0.0, "WorldEnv.rollout": 0.0}
    for batch in args.batches:
        for path, measure in (("world.step", world_rate), ("WorldEnv.rollout", env_rate)):
            rate = measure(args.env, vehicles, batch, args.decisions, args.device)
            best[path] = max(best[path], rate / peer)
            print(f"{path:>16} B={batch:5d}: {rate:9.1f} steps/s = {rate / peer:7.1f}x highway-env")
    print("best: " + ", ".join(f"{path} {ratio:.1f}x" for path, ratio in best.items()))
    largest = max(args.batches)
    for count in densities:
        rate = world_rate(args.env, count, largest, args.decisions, args.device)
        print(f"  {count} SVs, B={largest}: {rate:9.1f} steps/s")


if __name__ == "__main__":
    main()
