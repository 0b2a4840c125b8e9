"""Tracking plots of the closed loop: reference vs driven path, tracking error over time.

``python -m bida.motion plot`` (:mod:`bida.motion.__main__`) drives one lane change (empty
highway, 30 m/s) and one left turn of the rule-based decision-maker (empty T-intersection)
through planner + MPC and writes ``docs/lane_change_tracking.png`` and ``docs/turn_tracking.png``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from bida.envs.scenarios.highway import HighwayScenario
from bida.motion.closed_loop import EpisodeTrace, LowerLevel
from bida.motion.config import load_motion_config


def tracking_figure(trace: EpisodeTrace, title: str) -> Figure:
    """Left: reference and driven path (x, y as highway-env draws them, y down). Right: lateral
    and heading error to the time-matched reference point."""
    fig, (path_ax, err_ax) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    path_ax.plot(trace.column("ref_x"), trace.column("ref_y"), "--", lw=2, label="reference")
    path_ax.plot(trace.column("x"), trace.column("y"), lw=1, label="driven")
    path_ax.invert_yaxis()
    path_ax.set(xlabel="x [m]", ylabel="y [m]", title=title)
    path_ax.legend()
    t = trace.column("t")
    err_ax.plot(t, 100 * trace.column("lateral_error"), label="lateral error [cm]")
    err_ax.plot(t, 100 * trace.column("heading_error"), label="heading error [crad]")
    err_ax.set(xlabel="t [s]", title="tracking error (MPC, every 0.05 s step)")
    err_ax.axhline(0.0, color="0.6", lw=0.5)
    err_ax.legend()
    return fig


def lane_change_trace(speed: float = 30.0) -> EpisodeTrace:
    """One lane change at `speed` [m/s] on the empty highway, then lane keeping (6 s)."""
    kmh = speed * 3.6
    env = HighwayScenario(
        config={
            "vehicles_count": 0,
            "ego_speed_kmh": kmh,
            "ego_target_speeds_kmh": [60.0, 75.0, 90.0, kmh, 120.0],
        }
    )
    env.reset(seed=0)
    lower = LowerLevel(load_motion_config())
    lower.attach(env)
    index = env.action_type.actions_indexes
    lane = env.vehicle.lane_index[2]
    env.step(index["LANE_RIGHT" if lane < env.params.lanes - 1 else "LANE_LEFT"])
    for _ in range(11):
        env.step(index["IDLE"])
    return lower.trace


def write_tracking_figures(turn: EpisodeTrace, out: Path) -> list[Path]:
    """Write the lane change's (driven here) and the left `turn`'s tracking figures into `out`
    (the turn comes from a decision-maker, which this layer does not import)."""
    out.mkdir(parents=True, exist_ok=True)
    figures = {
        "lane_change_tracking.png": tracking_figure(lane_change_trace(), "lane change, 30 m/s"),
        "turn_tracking.png": tracking_figure(turn, "left turn at the T-intersection"),
    }
    for name, fig in figures.items():
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    return [out / name for name in figures]
