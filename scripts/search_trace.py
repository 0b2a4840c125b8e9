"""One T scene at the decision level under BIDA: each decision's action, the ego, and the root's
visits, Q, prior and value (docs/results.md traces scenes with it).

    python scripts/search_trace.py --seed 100000 [--checkpoint <run dir>] [--vehicles 8]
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
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--checkpoint", default=None, help="a training run (default: shipped)")
    parser.add_argument("--vehicles", type=int, default=8)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = decision_config("bida", args.vehicles, args.seed, args.checkpoint)
    world = seeded_world(IntersectionConfig(vehicles_count=args.vehicles), args.seed, 1)
    decide = make_batched_decider(cfg, world)
    observation = world.observe()
    for step in range(int(world.p.duration * world.p.policy_frequency)):
        action = decide(world, observation)
        tree = decide.last.tree
        out = world.step(action)
        s = world.state
        rounded = lambda t: [round(v, 2) for v in t[0, 0].tolist()]  # noqa: E731
        print(
            f"t={step / world.p.policy_frequency:4.1f} s action={int(action[0])} "
            f"speed={float(s['speed'][0, 0]):4.1f} y={float(s['y'][0, 0]):6.1f} "
            f"visits={rounded(tree.child_visits)} q={rounded(tree.child_q)} "
            f"prior={rounded(tree.prior)} value={float(tree.value[0, 0]):.2f}"
        )
        observation = out["observation"]
        if bool(out["terminated"][0] | out["truncated"][0]):
            break
    print("success" if bool(out["success"][0]) else "no success")


if __name__ == "__main__":
    main()
