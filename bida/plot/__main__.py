"""``python -m bida.plot scene --out docs/highway.png [overrides...]``: draw a scenario's scene."""

from __future__ import annotations

import argparse

import gymnasium as gym

from bida.baselines.rule import RuleDriver
from bida.config import compose
from bida.envs import SCENARIOS
from bida.envs.torchrl_env import scenario_config
from bida.plot.scene import save_scene


def scene(args: argparse.Namespace) -> None:
    cfg = compose(args.overrides)
    env = gym.make(SCENARIOS[cfg.env.name], config=scenario_config(cfg.env, cfg.reward))
    env.reset(seed=args.seed)
    driver = RuleDriver()
    for _ in range(args.steps):
        env.step(driver(env))
    u = env.unwrapped
    if cfg.env.name == "highway":
        x = u.vehicle.position[0]
        window, size = (x - 90, x + 210, -4.0, cfg.env.lanes * cfg.env.lane_width), (14, 3)
        title = f"highway, {cfg.env.vehicles_count} SVs: ego (green) to lane {u.target_lane}"
    else:
        window, size = (-60, 60, -30, 50), (8, 6)
        title = f"T-intersection, {cfg.env.vehicles_count} SVs, pedestrians (red) on two crosswalks"
    save_scene(u, args.out, window=window, title=title, size=size)
    print(f"wrote {args.out}")


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m bida.plot")
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("scene", help="draw one scene of a scenario (after a few rule steps)")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=2, help="rule-driver decisions before drawing")
    p.add_argument("overrides", nargs="*", help="config overrides, e.g. env=intersection")
    p.set_defaults(run=scene)
    args = parser.parse_args()
    args.run(args)


if __name__ == "__main__":
    main()
