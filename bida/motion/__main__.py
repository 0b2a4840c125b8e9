"""``python -m bida.motion closed-loop|plot``: the rule-based decision-maker through the lattice
planner + MPC.

``closed-loop --scenario highway --episodes 20`` prints success, collisions, task time and
tracking error, and why the MPC fell back; ``lane-change [--motion lattice.w_time=100]`` times
one lane change on an empty highway through highway-env's controllers and through planner +
MPC, ``left-turn [--motion ...]`` the rule driver's left turn at the empty T, both with their
peak lateral acceleration; ``plot [--out docs]`` writes the tracking figures of
:mod:`bida.motion.plot`.
The rule driver lives above the motion layer (``bida.baselines.rule.rule_episodes``), so
only this entry point imports it.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path

from omegaconf import OmegaConf

from bida.baselines.rule import RuleDriver, rule_episodes
from bida.cli import Parser, count, one_line_errors
from bida.envs.core.registry import SCENARIOS
from bida.envs.scenarios.highway import HighwayScenario
from bida.envs.scenarios.intersection import IntersectionScenario
from bida.motion.closed_loop import LowerLevel, summarize
from bida.motion.config import load_motion_config
from bida.motion.plot import write_tracking_figures


def closed_loop(args: argparse.Namespace) -> None:
    """Run the episodes; print each outcome and the summary."""
    config = {} if args.vehicles is None else {"vehicles_count": args.vehicles}
    traces = rule_episodes(args.scenario, args.episodes, args.seed, config)
    for trace in traces:
        print(f"seed {trace.seed}: {trace.outcome}, task time {trace.task_time:.2f} s")
    for key, value in summarize(traces).items():
        print(f"{key}: {value:.4g}" if isinstance(value, float) else f"{key}: {value}")
    statuses = Counter(r.status for t in traces for r in t.steps if r.fallback)
    standing = sum(r.speed < 0.1 for t in traces for r in t.steps if r.fallback)
    print(f"mpc_fallback_statuses: {dict(statuses)} ({standing} with the ego standing)")


class LateralAcceleration:
    """The largest lateral acceleration (speed x yaw rate) of `vehicle` over its simulation
    steps from now on."""

    def __init__(self, vehicle) -> None:
        self.peak = 0.0
        step = vehicle.step

        def measured(dt: float) -> None:
            heading = vehicle.heading
            step(dt)
            self.peak = max(self.peak, abs(vehicle.speed * (vehicle.heading - heading) / dt))

        vehicle.step = measured


def _lower_levels(args: argparse.Namespace) -> list[tuple[str, LowerLevel | None]]:
    motion = load_motion_config(**OmegaConf.to_container(OmegaConf.from_dotlist(args.motion)))
    return [("highway-env's controllers", None), ("planner + MPC", LowerLevel(motion))]


def lane_change(args: argparse.Namespace) -> None:
    """Seconds from a lane-change decision until the ego's lane index changes, on an empty
    highway at 100 km/h, through highway-env's controllers and through planner + MPC, and the
    peak lateral acceleration on the way."""
    for name, lower in _lower_levels(args):
        env = HighwayScenario(config={"vehicles_count": 0, "ego_speed_kmh": 100.0})
        env.reset(seed=0)
        if lower is not None:
            lower.attach(env)
        lateral = LateralAcceleration(env.vehicle)
        start = env.vehicle.lane_index[2]
        index = env.action_type.actions_indexes
        action = index["LANE_LEFT" if start > 0 else "LANE_RIGHT"]
        period = 1.0 / env.params.policy_frequency
        crossed = None
        for k in range(10):
            env.step(action if k == 0 else index["IDLE"])
            if crossed is None and env.vehicle.lane_index[2] != start:
                crossed = (k + 1) * period
        print(
            f"{name}: the lane index changes within {crossed} s of the decision, "
            f"peak lateral acceleration {lateral.peak:.1f} m/s^2"
        )


def left_turn(args: argparse.Namespace) -> None:
    """The rule driver's left turn at the empty T-intersection through highway-env's controllers
    and through planner + MPC: the intersection-passing time and the peak lateral
    acceleration."""
    for name, lower in _lower_levels(args):
        env = IntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0})
        env.reset(seed=0)
        if lower is not None:
            lower.attach(env)
        lateral, driver = LateralAcceleration(env.vehicle), RuleDriver()
        done, info = False, {}
        while not done:
            _, _, terminated, truncated, info = env.step(driver(env))
            done = terminated or truncated
        print(
            f"{name}: {'success' if info['success'] else 'no success'} in "
            f"{info['task_time']:.2f} s, peak lateral acceleration {lateral.peak:.1f} m/s^2"
        )


def plot(args: argparse.Namespace) -> None:
    """Drive the left turn at the empty T-intersection, then write both tracking figures."""
    empty = {"vehicles_count": 0, "pedestrians_per_crosswalk": 0}
    (turn,) = rule_episodes("intersection", 1, seed=0, config=empty)
    for path in write_tracking_figures(turn, args.out):
        print(path)


@one_line_errors
def main(argv: list[str] | None = None) -> None:
    """Parse the sub-command and run it."""
    parser = Parser(prog="python -m bida.motion")
    commands = parser.add_subparsers(dest="command", required=True)
    c = commands.add_parser("closed-loop", help="rule-driver episodes, outcomes, tracking error")
    c.add_argument("--scenario", choices=sorted(SCENARIOS), default="highway")
    c.add_argument("--episodes", type=count(1), default=20)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--vehicles", type=int, default=None, help="vehicles_count override")
    c.set_defaults(run=closed_loop)
    lc = commands.add_parser("lane-change", help="one lane change's time, both lower levels")
    lc.add_argument(
        "--motion", nargs="*", default=[], help="motion overrides, e.g. lattice.w_time=100"
    )
    lc.set_defaults(run=lane_change)
    lt = commands.add_parser("left-turn", help="the empty T's left turn, both lower levels")
    lt.add_argument("--motion", nargs="*", default=[], help="motion overrides")
    lt.set_defaults(run=left_turn)
    p = commands.add_parser("plot", help="tracking figures: a lane change and a left turn")
    p.add_argument("--out", type=Path, default=Path("docs"), help="directory of the PNGs")
    p.set_defaults(run=plot)
    args = parser.parse_args(argv)
    args.run(args)


if __name__ == "__main__":
    main()
