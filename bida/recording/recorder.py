"""Rerun recordings of test episodes: one ``.rrd`` per episode, to watch in the viewer.

On the time line ``sim_time`` (seconds, at the simulation rate once a :class:`LowerLevel` drives
the ego) a :class:`Recorder` logs the road (``scene/lanes``), every road user as its own entity
with its history, ``scene/vehicles/<id>`` (the ego is id 0; an oriented outline with its id and
speed: ``Boxes2D`` cannot turn, and the T's turning vehicles must) and ``scene/pedestrians/<id>``,
cleared when it leaves, beside the ids present now (``scene/vehicles``, ``scene/pedestrians``),
the planned trajectory (``scene/plan``), the MPC's predicted horizon (``scene/mpc``), tracking
errors (``tracking/*``), controls (``controls/*``), the reward terms (``reward/*``) and, at each
decision, the search tree laid out by depth and action (``tree/*``). The time series are kept
through the episode and sent as columns (``rr.send_columns``) when it closes, one call per
series instead of one log call per sample. The scene and tree data of each decision are also kept
as :class:`~bida.recording.layout.DecisionSnapshot` for static figures (:mod:`bida.plot.decision`).
"""

from __future__ import annotations

from collections import defaultdict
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
SERIES = {
    "lateral_error": ("tracking/lateral_error", "lateral error [m]"),
    "heading_error": ("tracking/heading_error", "heading error [rad]"),
    "solve_ms": ("tracking/mpc_solve_ms", "MPC solve time [ms]"),
    "acceleration": ("controls/acceleration", "acceleration [m/s²]"),
    "steering": ("controls/steering", "steering [rad]"),
}
"""Per field of the lower level's ``StepRecord``: its entity and its own view's name (unit)."""
REWARD = ("reward", "reward terms [-]")
"""The reward terms' entity prefix and view: every term is unitless."""


class Recorder:
    """Writes one episode to `path` (``.rrd``). Create it after the episode's reset (and after
    ``lower.attach``); given `lower`, it records every simulation step itself."""

    def __init__(self, path: Path, env: gym.Env, lower: LowerLevel | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.env = env.unwrapped
        self.rec = rr.RecordingStream("bida", recording_id=self.path.stem)
        self.rec.save(self.path, default_blueprint=blueprint(self.env))
        self.ids: dict[int, tuple[int, object]] = {}  # id() -> (road user id, the road user)
        self.shown: set[str] = set()  # the scene's entities logged in the latest frame
        self.series: dict[str, tuple[list[float], list[float]]] = defaultdict(lambda: ([], []))
        self.lanes = lane_lines(self.env.road)
        self.logged_steps = 0
        self.plan = None
        self.decisions: list[DecisionSnapshot] = []
        self.rec.log(
            "scene/lanes", rr.LineStrips2D(self.lanes, colors=(160, 160, 160)), static=True
        )
        self.users()  # ids by order at reset: the ego 0, then road.vehicles, then pedestrians
        if lower is not None:
            if not isinstance(lower.mpc, _KeepLastSolve):
                lower.mpc = _KeepLastSolve(lower.mpc)
            self.env.vehicle.controller = _RecordingController(lower, self, env)

    def _time(self, t: float) -> None:
        self.rec.set_time("sim_time", duration=float(t))

    def _id(self, user: object) -> int:
        """`user`'s id in this episode: its rank of first appearance. The user is held, so
        that its ``id()`` cannot pass to a road user created after it has left."""
        key = id(user)
        if key not in self.ids:
            self.ids[key] = (len(self.ids), user)
        return self.ids[key][0]

    def users(self) -> RoadUsers:
        """The road users now, ego first, each with its id in this episode."""
        env = self.env
        everyone = [env.vehicle, *env.road_users()]
        kinds = ["ego"] + [
            "pedestrian" if isinstance(u, Pedestrian) else "vehicle" for u in everyone[1:]
        ]
        return RoadUsers(
            ids=np.array([self._id(u) for u in everyone]),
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
            t = float(info.get("sim_time", env.unwrapped.sim_time))
            for key, value in info.items():
                if key.startswith("reward_"):
                    self._sample(f"{REWARD[0]}/{key[7:]}", t, float(value))

    def _sample(self, entity: str, t: float, value: float) -> None:
        times, values = self.series[entity]
        times.append(t)
        values.append(value)

    def _send_series(self) -> None:
        """Send every time series kept so far, one column each with its ``sim_time``."""
        for entity, (times, values) in self.series.items():
            self.rec.send_columns(
                entity,
                # a list: rerun rounds its seconds to ns as `set_time` does (an array's it cuts)
                indexes=[rr.TimeColumn("sim_time", duration=times)],
                columns=rr.Scalars.columns(scalars=values),
            )
        self.series.clear()

    def _log_users(self, users: RoadUsers) -> None:
        """Each road user on its own entity and the ids of each kind on its group's; the
        entities of road users that have left are cleared."""
        colors, labels = users.colors(), users.labels
        half = [Pedestrian.LENGTH / 2] * 2
        frame: dict[str, list] = {}
        present: dict[str, list[int]] = {"scene/vehicles": [], "scene/pedestrians": []}
        for i, (uid, kind) in enumerate(zip(users.ids, users.kinds, strict=True)):
            style = {"colors": [colors[i]], "labels": [labels[i]]}
            if kind == "pedestrian":
                group = "scene/pedestrians"
                shape = rr.Boxes2D(centers=[users.centres[i]], half_sizes=[half], **style)
            else:
                group, shape = "scene/vehicles", rr.LineStrips2D([users.outlines[i]], **style)
            present[group].append(int(uid))
            frame[f"{group}/{uid}"] = [shape, rr.AnyValues(speed=float(users.speeds[i]))]
        frame.update({group: [rr.AnyValues(ids=ids)] for group, ids in present.items() if ids})
        for path in sorted(self.shown - frame.keys()):
            self.rec.log(path, rr.Clear(recursive=False))
        for path, archetypes in frame.items():
            self.rec.log(path, *archetypes)
        self.shown = set(frame)

    def _log_lower(self, lower: LowerLevel) -> None:
        for record in lower.trace.steps[self.logged_steps :]:
            for name, (entity, _) in SERIES.items():
                self._sample(entity, record.t, getattr(record, name))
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
        """Send the time series, flush and close the file."""
        self._send_series()
        self.rec.flush()
        self.rec.disconnect()


def blueprint(env: gym.Env) -> rrb.Blueprint:
    """The viewer's layout: the scene (the junction, or the first 210 m of the highway drive)
    over the time series, one view per series of :data:`SERIES` and one for the reward terms, so
    that each view's axis has one unit; the search tree beside them."""
    x0, x1, y0, y1 = env.unwrapped.view_window()
    bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1])
    views = [*SERIES.values(), REWARD]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="scene", origin="scene", visual_bounds=bounds),
                rrb.Grid(
                    *(rrb.TimeSeriesView(name=name, origin=entity) for entity, name in views),
                    grid_columns=3,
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
