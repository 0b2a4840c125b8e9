"""One T scene in closed loop on the batched world: each decision's action, the ego, the plan's
tier and the nearest pedestrian (docs/results.md traces the closed loop's collisions with it).

    python scripts/closed_loop_trace.py --method bida --seed 50 [--vehicles 8] [--last 8]
"""

from __future__ import annotations

import argparse

import torch
from omegaconf import OmegaConf

from bida.config import compose
from bida.deciders import make_batched_decider
from bida.evaluate import batched_world
from bida.motion.batched import BatchedLowerLevel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="bida")
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--last", type=int, default=8, help="decisions printed, the last ones")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = compose(
        [
            f"method={args.method}",
            "env.backend=torch",
            "eval.closed_loop=true",
            f"+eval/cell=intersection_{args.vehicles}",
            f"eval.seed={args.seed}",
            "eval.episodes=1",
        ]
    )
    world = batched_world(cfg)
    lower = BatchedLowerLevel(OmegaConf.to_object(cfg.motion), world, [args.seed])
    decide = make_batched_decider(cfg, world)
    lines = []
    for step in range(int(world.p.duration * world.p.policy_frequency)):
        with torch.no_grad():
            action = decide(world, world.observe().float())
        out = world.step(action)
        s = world.state
        x, y = s["walk_x"][0], s["walk_y"][0]
        k = int(torch.hypot(x - s["x"][0, 0], y - s["y"][0, 0]).argmin())
        lines.append(
            f"t={step / world.p.policy_frequency:4.1f} s action={int(action[0])} "
            f"ego=({float(s['x'][0, 0]):.2f}, {float(s['y'][0, 0]):.2f}) "
            f"speed={float(s['speed'][0, 0]):.2f} heading={float(s['heading'][0, 0]):.2f} "
            f"plan={lower.levels[0].last_plan.tier} pedestrian=({float(x[k]):.2f}, "
            f"{float(y[k]):.2f}) at {float(s['walk_v'][0, k]):.2f} m/s, held "
            f"{bool(s['walk_held'][0, k])}"
        )
        if bool(out["terminated"][0] | out["truncated"][0]):
            break
    print("\n".join(lines[-args.last :]))
    print({key: out[key][0].item() for key in ("success", "crashed", "collision_with")})


if __name__ == "__main__":
    main()
