"""How the T's timeouts end: those that end after a long stand at target speed 0, under one
method at the decision level (docs/results.md: waiting, or a policy that does not restart).

    python scripts/standing_timeouts.py --method sac|bida [--checkpoint <run dir>]
        [--scenes 200] [--seed 100000] [--vehicles 8] [--decisions 40]
"""

from __future__ import annotations

import argparse

import torch
from decision_config import decision_config

from bida.deciders import make_batched_decider
from bida.envs.core.config import IntersectionConfig
from bida.envs.core.registry import seeded_world


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", choices=["sac", "bida"], required=True)
    parser.add_argument("--checkpoint", default=None, help="a training run (default: shipped)")
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=100000)
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--decisions", type=int, default=40, help="the stand's length")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = decision_config(args.method, args.vehicles, args.seed, args.checkpoint)
    n = args.scenes
    world = seeded_world(IntersectionConfig(vehicles_count=args.vehicles), args.seed, n)
    decide = make_batched_decider(cfg, world)
    observation = world.observe()
    done, timeout = (torch.zeros(n, dtype=torch.bool) for _ in range(2))
    standing = torch.zeros(n)
    while not done.all():
        out = world.step(decide(world, observation))
        s = world.state
        stood = (s["speed"][:, 0] < 0.1) & (s["target_speed"][:, 0] <= 0)
        standing = torch.where(done, standing, torch.where(stood, standing + 1, 0.0))
        ended = (out["terminated"] | out["truncated"]).reshape(-1) & ~done
        timeout |= ended & out["timeout"].reshape(-1)
        done |= ended
        observation = out["observation"]
    stand = timeout & (standing >= args.decisions)
    seeds = [args.seed + i for i in stand.nonzero().flatten().tolist()]
    print(
        f"{args.method}: {int(timeout.sum())} timeouts, {len(seeds)} of them ending after >= "
        f"{args.decisions} decisions standing at target speed 0; seeds: {seeds}"
    )


if __name__ == "__main__":
    main()
