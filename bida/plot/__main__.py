"""``python -m bida.plot scene --out x.png [overrides]`` / ``python -m bida.plot curves DIR``
(Fig. 3, the final greedy returns of its runs and the networks the rule picks)."""

from __future__ import annotations

import argparse
from pathlib import Path

from bida.baselines.rule import RuleDriver
from bida.cli import Parser, count, one_line_errors
from bida.config import compose
from bida.envs.make import make_scenario
from bida.plot.curves import plot_curves
from bida.plot.final_returns import FINAL_SEED, final_returns, markdown_table, write_final_returns
from bida.plot.scene import save_scene


def scene(args: argparse.Namespace) -> None:
    cfg = compose(args.overrides)
    env = make_scenario(cfg)
    env.reset(seed=args.seed)
    driver = RuleDriver()
    for _ in range(args.steps):
        env.step(driver(env))
    u = env.unwrapped
    x0, x1, y0, y1 = window = u.view_window()
    size = (14.0, max(3.0, 14.0 * (y1 - y0) / (x1 - x0)))
    save_scene(u, args.out, window=window, title=u.caption(), size=size)
    print(f"wrote {args.out}")


def curves(args: argparse.Namespace) -> None:
    root = Path(args.run_dir)
    png = Path(args.out) if args.out else root / "curves.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    rows = plot_curves(root, png, png.with_suffix(".csv"), args.bins, args.by_folder)
    groups = sorted({(r["scenario"], r["algo"], r["group"], r["seeds"]) for r in rows})
    for scenario, algo, group, seeds in groups:
        print(f"{scenario} {algo} {group}".strip() + f": {seeds} seeds")
    print(f"wrote {png} and {png.with_suffix('.csv')}")
    if args.final_scenes:
        finals = final_returns(root, args.final_scenes, args.final_seed)
        table = png.with_name("final_returns.csv")
        write_final_returns(finals, table)
        print(markdown_table(finals))
        print(f"wrote {table}")


@one_line_errors
def main() -> None:
    parser = Parser(prog="python -m bida.plot")
    commands = parser.add_subparsers(dest="command", required=True)
    p = commands.add_parser("scene", help="draw one scene of a scenario (after a few rule steps)")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=2, help="rule-driver decisions before drawing")
    p.add_argument("overrides", nargs="*", help="config overrides, e.g. env=intersection")
    p.set_defaults(run=scene)
    c = commands.add_parser("curves", help="Fig. 3: reward curves of a (multi)run directory")
    c.add_argument("run_dir")
    c.add_argument("--out", help="PNG path (default: <run_dir>/curves.png); the CSV goes beside it")
    c.add_argument("--bins", type=count(1), default=50)
    c.add_argument(
        "--by-folder",
        action="store_true",
        help="a curve per algorithm and top folder under run_dir (sweeps side by side)",
    )
    c.add_argument(
        "--final-scenes",
        type=count(0),
        default=100,
        help="scenes of the final greedy-return table and the networks' rule (0: none)",
    )
    c.add_argument("--final-seed", type=count(0), default=FINAL_SEED)
    c.set_defaults(run=curves)
    args = parser.parse_args()
    args.run(args)


if __name__ == "__main__":
    main()
