"""A run's value network against the discounted return its own greedy policy realises, on the
batched T's scenes (docs/results.md: how well the values of a run hold on its own episodes).

    python scripts/value_calibration.py <run dir> [--scenes 200] [--seed 100000] [--vehicles 8]
"""

from __future__ import annotations

import argparse

import torch

from bida.envs.core.config import IntersectionConfig
from bida.envs.core.registry import seeded_world
from bida.rl.agent import load_agent
from bida.search.policies import module_prior, module_value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=100000)
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--gamma", type=float, default=0.95, help="the run's discount")
    args = parser.parse_args()
    torch.set_num_threads(1)
    actor, value = load_agent(args.run, env="intersection")
    prior, estimate = module_prior(actor), module_value(value)
    world = seeded_world(IntersectionConfig(vehicles_count=args.vehicles), args.seed, args.scenes)
    observation, done = world.observe(), torch.zeros(args.scenes, dtype=torch.bool)
    values, rewards, alive = [], [], []
    with torch.no_grad():
        while not done.all():
            values.append(torch.where(done, 0.0, estimate(observation)))
            out = world.step(prior(observation).argmax(-1))
            rewards.append(torch.where(done, 0.0, out["reward"].reshape(-1)))
            alive.append(~done)
            done = done | (out["terminated"] | out["truncated"]).reshape(-1)
            observation = out["observation"]
    ret, returns = torch.zeros(args.scenes), []
    for reward in reversed(rewards):
        ret = reward + args.gamma * ret
        returns.append(ret)
    live = torch.stack(alive)
    error = (torch.stack(values) - torch.stack(returns[::-1]))[live]
    print(
        f"{args.run}: {int(live.sum())} states, value - realised return: mean "
        f"{float(error.mean()):.2f}, RMS {float(error.pow(2).mean().sqrt()):.2f}"
    )


if __name__ == "__main__":
    main()
