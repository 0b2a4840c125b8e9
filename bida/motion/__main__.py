"""``python -m bida.motion closed-loop|plot``: the rule-based decision-maker through the lattice
planner + MPC.

``closed-loop --scenario highway --episodes 20`` prints success, collisions, task time and
tracking error; ``plot [--out docs]`` writes the tracking figures of :mod:`bida.motion.plot`.
The rule driver lives above the motion layer (``bida.baselines.rule.rule_episodes``), so
only this entry point imports it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bida.baselines.rule import rule_episodes
from bida.envs.core.registry import SCENARIOS
from bida.motion.closed_loop import summarize
from bida.motion.plot import write_tracking_figures


def closed_loop(args: argparse.Namespace) -> None:
    """Run the episodes; print each outcome and the summary."""
    config = {} if args.vehicles is None else {"vehicles_count": args.vehicles}
    traces = rule_episodes(args.scenario, args.episodes, args.seed, config)
    for trace in traces:
        print(f"seed {trace.seed}: {trace.outcome}, task time {trace.task_time:.2f} s")
    for key, value in summarize(traces).items():
        print(f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}")


def plot(args: argparse.Namespace) -> None:
    """Drive the left turn at the empty T-intersection, then write both tracking figures."""
    empty = {"vehicles_count": 0, "pedestrians_per_crosswalk": 0}
    (turn,) = rule_episodes("intersection", 1, seed=0, config=empty)
    for path in write_tracking_figures(turn, args.out):
        print(path)


def main(argv: list[str] | None = None) -> None:
    """Parse the sub-command and run it."""
    parser = argparse.ArgumentParser(prog="python -m bida.motion")
    commands = parser.add_subparsers(dest="command", required=True)
    c = commands.add_parser("closed-loop", help="rule-driver episodes, outcomes, tracking error")
    c.add_argument("--scenario", choices=sorted(SCENARIOS), default="highway")
    c.add_argument("--episodes", type=int, default=20)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--vehicles", type=int, default=None, help="vehicles_count override")
    c.set_defaults(run=closed_loop)
    p = commands.add_parser("plot", help="tracking figures: a lane change and a left turn")
    p.add_argument("--out", type=Path, default=Path("docs"), help="directory of the PNGs")
    p.set_defaults(run=plot)
    args = parser.parse_args(argv)
    args.run(args)


if __name__ == "__main__":
    main()
