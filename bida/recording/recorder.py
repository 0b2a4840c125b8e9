"""Rerun recordings of test episodes: one ``.rrd`` per episode, to watch in the viewer.

On the time line ``sim_time`` (seconds, at the simulation rate once a :class:`LowerLevel` drives
the ego) a :class:`Recorder` logs the road (``scene/lanes``), every road user as an oriented
outline with its id and speed (``scene/vehicles``; ``Boxes2D`` cannot turn, and the T's turning
vehicles must), pedestrians (``scene/pedestrians``), the planned trajectory (``scene/plan``), the
MPC's predicted horizon (``scene/mpc``), tracking errors (``tracking/*``), controls
(``controls/*``), the reward terms (``reward/*``) and, at each decision, the search tree laid
out by depth and action (``tree/*``). The scene and tree data of each decision are also kept as
:class:`~bida.recording.layout.DecisionSnapshot` for static figures (:mod:`bida.plot.decision`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from tensordict import TensorDict

from bida.envs.scenarios.pedestrians import Pedestrian
from bida.motion.closed_loop import LowerLevel
from bida.recording.layout import (
    CHOSEN,
    HORIZON,
    NODE,
    PLAN,
    DecisionSnapshot,
    RoadUsers,
    TreeLayout,
    lane_lines,
    outline,
    tree_layout,
)


# --- the lower level's MPC result -------------------------------------------------------
class _KeepLastSolve:
    """Stands in for a :class:`LowerLevel`'s MPC and keeps its last result (the predicted
    horizon), which the lower level itself does not."""

    def __init__(self, mpc) -> None:
        self.mpc = mpc
        self.last = None

    def solve(self, *args, **kwargs):
        self.last = self.mpc.solve(*args, **kwargs)
        return self.last

    def fallback(self, *args, **kwargs):
        self.last = self.mpc.fallback(*args, **kwargs)
        return self.last

    def __getattr__(self, name: str):
        return getattr(self.mpc, name)


class _RecordingController:
    """The ego's controller: the lower level, with a recorded frame at every simulation step."""

    def __init__(self, lower: LowerLevel, recorder: Recorder, env: gym.Env) -> None:
        self.lower, self.recorder, self.env = lower, recorder, env

    def decide(self, ego) -> None:
        self.lower.decide(ego)

    def control(self, ego) -> tuple[float, float]:
        controls = self.lower.control(ego)
        self.recorder.step(self.env, lower=self.lower)
        return controls


# --- the recorder --------------------------------------------------------------------------
class Recorder:
    """Writes one episode to `path` (``.rrd``). Create it after the episode's reset (and after
    ``lower.attach``); given `lower`, it records every simulation step itself."""

    def __init__(self, path: Path, env: gym.Env, lower: LowerLevel | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.env = env.unwrapped
        self.rec = rr.RecordingStream("bida", recording_id=self.path.stem)
        self.rec.save(self.path, default_blueprint=blueprint(self.env))
        self.ids: dict[int, int] = {}
        self.lanes = lane_lines(self.env.road)
        self.logged_steps = 0
        self.plan = None
        self.decisions: list[DecisionSnapshot] = []
        self.rec.log(
            "scene/lanes", rr.LineStrips2D(self.lanes, colors=(160, 160, 160)), static=True
        )
        if lower is not None:
            if not isinstance(lower.mpc, _KeepLastSolve):
                lower.mpc = _KeepLastSolve(lower.mpc)
            self.env.vehicle.controller = _RecordingController(lower, self, env)

    def _time(self, t: float) -> None:
        self.rec.set_time("sim_time", duration=float(t))

    def users(self) -> RoadUsers:
        env = self.env
        everyone = [env.vehicle, *env.road_users()]
        ids = [self.ids.setdefault(id(u), len(self.ids)) for u in everyone]
        kinds = ["ego"] + [
            "pedestrian" if isinstance(u, Pedestrian) else "vehicle" for u in everyone[1:]
        ]
        return RoadUsers(
            ids=np.array(ids),
            kinds=kinds,
            centres=np.array([u.position for u in everyone], dtype=float),
            outlines=np.stack(
                [outline(*u.position, u.heading, u.LENGTH, u.WIDTH) for u in everyone]
            ),
            speeds=np.array([u.speed for u in everyone], dtype=float),
        )

    def step(self, env: gym.Env, info: dict | None = None, lower: LowerLevel | None = None) -> None:
        """Log the scene now; with `lower`, its new trace records, plan and MPC horizon; with
        `info`, the reward terms of the decision just simulated."""
        self._time(env.unwrapped.sim_time)
        self._log_users(self.users())
        if lower is not None:
            self._log_lower(lower)
        if info is not None:
            self._time(float(info.get("sim_time", env.unwrapped.sim_time)))
            for key, value in info.items():
                if key.startswith("reward_"):
                    self.rec.log(f"reward/{key[7:]}", rr.Scalars(float(value)))

    def _log_users(self, users: RoadUsers) -> None:
        vehicles = [i for i, k in enumerate(users.kinds) if k != "pedestrian"]
        walkers = [i for i, k in enumerate(users.kinds) if k == "pedestrian"]
        colors, labels = users.colors(), users.labels
        self.rec.log(
            "scene/vehicles",
            rr.LineStrips2D(
                users.outlines[vehicles],
                colors=[colors[i] for i in vehicles],
                labels=[labels[i] for i in vehicles],
            ),
            rr.AnyValues(vehicle_id=users.ids[vehicles], speed=users.speeds[vehicles]),
        )
        half = np.full((len(walkers), 2), Pedestrian.LENGTH / 2)
        self.rec.log(
            "scene/pedestrians",
            rr.Boxes2D(
                centers=users.centres[walkers],
                half_sizes=half,
                colors=[colors[i] for i in walkers],
                labels=[labels[i] for i in walkers],
            ),
            rr.AnyValues(pedestrian_id=users.ids[walkers], speed=users.speeds[walkers]),
        )

    def _log_lower(self, lower: LowerLevel) -> None:
        for record in lower.trace.steps[self.logged_steps :]:
            self._time(record.t)
            for name in ("lateral_error", "heading_error"):
                self.rec.log(f"tracking/{name}", rr.Scalars(getattr(record, name)))
            for name in ("acceleration", "steering"):
                self.rec.log(f"controls/{name}", rr.Scalars(getattr(record, name)))
            self.rec.log("tracking/mpc_solve_ms", rr.Scalars(record.solve_ms))
        self.logged_steps = len(lower.trace.steps)
        if lower.plan is not self.plan:
            self.plan = lower.plan
            self._log_plan()
        last = getattr(lower.mpc, "last", None)
        if last is not None and np.isfinite(last.predicted).all():
            self.rec.log("scene/mpc", rr.LineStrips2D([last.predicted[:, :2]], colors=HORIZON))

    def _log_plan(self) -> None:
        if self.plan is None:
            self.rec.log("scene/plan", rr.Clear(recursive=False))
            return
        xy = np.stack([self.plan.x, self.plan.y], axis=1)
        self.rec.log("scene/plan", rr.LineStrips2D([xy], colors=PLAN, radii=0.3))
        pending = self.decisions[-1] if self.decisions else None
        if pending is not None and pending.plan is None:
            self.decisions[-1] = replace(pending, plan=xy)

    def decision(self, tree_export: TensorDict | None = None, action: int | None = None) -> None:
        """Log a decision: the chosen meta-action and, for the search, its tree."""
        t = self.env.sim_time
        self._time(t)
        name = "-" if action is None else self.env.action_names.get(int(action), str(action))
        self.rec.log("decision", rr.TextLog(f"t={t:.2f} s: {name}"))
        layout = None
        if tree_export is not None:
            layout = tree_layout(tree_export, self.env.action_names)
            self._log_tree(layout)
        self.decisions.append(DecisionSnapshot(t, name, self.users(), self.lanes, layout))

    def _log_tree(self, tree: TreeLayout) -> None:
        colors = np.where(tree.chosen[:, None], CHOSEN, NODE)
        self.rec.log(
            "tree/nodes",
            rr.Points2D(tree.positions, colors=colors, labels=tree.labels, radii=0.08),
            rr.AnyValues(q=tree.q, parent=tree.parents),
        )
        self.rec.log("tree/edges", rr.LineStrips2D(tree.edges(), colors=NODE, radii=0.02))
        chosen = [tree.positions[[0, i]] for i in np.flatnonzero(tree.chosen)]
        self.rec.log("tree/chosen", rr.LineStrips2D(chosen, colors=CHOSEN, radii=0.05))

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.flush()
        self.rec.disconnect()


def blueprint(env: gym.Env) -> rrb.Blueprint:
    """The viewer's layout: the scene (around the ego's route) over the time series, the
    search tree beside them."""
    x0, x1, y0, y1 = env.unwrapped.view_window()
    bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="scene", origin="scene", visual_bounds=bounds),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="tracking", origin="tracking"),
                    rrb.TimeSeriesView(name="controls", origin="controls"),
                    rrb.TimeSeriesView(name="reward terms", origin="reward"),
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(name="search tree", origin="tree"),
                rrb.TextLogView(name="decisions", origin="decision"),
                row_shares=[4, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
