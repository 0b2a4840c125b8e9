"""Rerun recordings of test episodes: one ``.rrd`` per episode, to watch in the viewer.

On the time line ``sim_time`` (seconds, at the simulation rate once a :class:`LowerLevel` drives
the ego) a :class:`Recorder` logs the road (``scene/lanes``), every road user as an oriented
outline with its id and speed (``scene/vehicles``; ``Boxes2D`` cannot turn, and the T's turning
vehicles must), pedestrians (``scene/pedestrians``), the planned trajectory (``scene/plan``), the
MPC's predicted horizon (``scene/mpc``), tracking errors (``tracking/*``), controls
(``controls/*``), the reward terms (``reward/*``) and, at each decision, the search tree laid
out by depth and action (``tree/*``). The scene and tree data of each decision are also kept as
:class:`DecisionSnapshot` for static figures (:mod:`bida.plot.decision`).

``python -m bida.recording --scenario intersection --out x.rrd --png x.png`` records an MCTS
episode through the planner + MPC and draws one decision.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict

from bida.envs.scenarios.pedestrians import Pedestrian
from bida.motion.closed_loop import LowerLevel

EGO, VEHICLE, PEDESTRIAN = (40, 180, 60), (70, 120, 220), (220, 50, 50)
PLAN, HORIZON, CHOSEN, NODE = (255, 150, 0), (200, 0, 200), (230, 30, 30), (120, 120, 120)


# --- the data of a frame ---------------------------------------------------------------
@dataclass(frozen=True)
class RoadUsers:
    """The road users of one frame: ego first, then vehicles, then pedestrians."""

    ids: np.ndarray  # [n] stable within an episode; the ego is 0
    kinds: list[str]  # ego | vehicle | pedestrian
    centres: np.ndarray  # [n, 2]
    outlines: np.ndarray  # [n, 5, 2] closed oriented rectangles
    speeds: np.ndarray  # [n] [m/s]

    @property
    def labels(self) -> list[str]:
        names = [
            "ego" if k == "ego" else f"#{i}" for i, k in zip(self.ids, self.kinds, strict=True)
        ]
        return [f"{n} {3.6 * v:.0f} km/h" for n, v in zip(names, self.speeds, strict=True)]

    def colors(self) -> list[tuple[int, int, int]]:
        return [{"ego": EGO, "vehicle": VEHICLE, "pedestrian": PEDESTRIAN}[k] for k in self.kinds]


def outline(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    """The closed rectangle ``[5, 2]`` of a box centred at (x, y) along `heading`."""
    corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1], [1, 1]]) * [length / 2, width / 2]
    c, s = np.cos(heading), np.sin(heading)
    return corners @ np.array([[c, s], [-s, c]]) + [x, y]


def lane_lines(road, spacing: float = 2.0) -> list[np.ndarray]:
    """Both sides of every lane of a highway-env road network, sampled every `spacing` m."""
    lines = []
    for lanes in (to for frm in road.network.graph.values() for to in frm.values()):
        for lane in lanes:
            s = np.linspace(0.0, lane.length, max(2, int(lane.length / spacing) + 1))
            for side in (-0.5, 0.5):
                lines.append(np.array([lane.position(si, side * lane.width_at(si)) for si in s]))
    return lines


@dataclass
class TreeLayout:
    """A search tree drawn as a graph: depth to the right, siblings ordered by action."""

    positions: np.ndarray  # [m, 2]
    parents: np.ndarray  # [m] index of the parent, -1 at the root
    labels: list[str]
    chosen: np.ndarray  # [m] bool: the chosen root action's node
    q: np.ndarray  # [m]

    def edges(self) -> list[np.ndarray]:
        return [self.positions[[p, i]] for i, p in enumerate(self.parents) if p >= 0]


def tree_layout(export: TensorDict, action_names: dict[int, str] | None = None) -> TreeLayout:
    """Lay out ``Tree.export`` of one root (batch ``[]`` or ``[1]``): a node's y is the mean of
    its children's, leaves take consecutive rows in depth-first order by action."""
    if export.batch_dims:
        export = export[0]
    valid = export["valid"].numpy()
    parent = export["parent"].numpy()[valid]
    action = export["action"].numpy()[valid]
    depth = export["depth"].numpy()[valid]
    visits, q = export["visits"].numpy()[valid], export["q"].numpy()[valid].astype(float)
    prior = export["prior"].numpy()
    chosen_action = int(export["chosen"])
    children: dict[int, list[int]] = {}
    for i in range(1, len(parent)):
        children.setdefault(int(parent[i]), []).append(i)
    y = np.zeros(len(parent))
    row = 0
    stack: list[tuple[int, bool]] = [(0, False)]
    while stack:  # post-order walk: children (by action) before their parent
        node, expanded = stack.pop()
        kids = sorted(children.get(node, []), key=lambda k: action[k])
        if not kids:
            y[node], row = row, row + 1
        elif expanded:
            y[node] = np.mean(y[kids])
        else:
            stack.append((node, True))
            stack.extend((k, False) for k in reversed(kids))
    names = action_names or {}
    labels = []
    for i in range(len(parent)):
        head = "root" if i == 0 else names.get(int(action[i]), f"a{action[i]}")
        p = "" if i == 0 else f" P{prior[parent[i], action[i]]:.2f}"
        labels.append(f"{head} N{int(visits[i])} Q{q[i]:.2f}{p}")
    return TreeLayout(
        positions=np.stack([depth.astype(float), y], axis=1),
        parents=parent.astype(int),
        labels=labels,
        chosen=(parent == 0) & (action == chosen_action),
        q=q,
    )


@dataclass
class DecisionSnapshot:
    """What a decision saw and did: the scene, the tree, the plan that followed."""

    time: float
    action: str
    users: RoadUsers
    lanes: list[np.ndarray]
    tree: TreeLayout | None
    plan: np.ndarray | None = None  # [T, 2]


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


def blueprint(env) -> rrb.Blueprint:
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


# --- a recorded MCTS episode -----------------------------------------------------------
def record_search_episode(
    cfg: DictConfig, path: Path, seed: int = 0, decisions: int = 4
) -> Recorder:
    """Record up to `decisions` decisions of the search ``cfg.method`` (``bida`` or ``mcts``, as
    ``bida.evaluate`` runs it) driving the ego through the planner + MPC; the closed recorder
    keeps its snapshots."""
    from bida.deciders import make_decider
    from bida.envs.make import make_scenario

    decide = make_decider(cfg)
    env = make_scenario(cfg)
    obs, _ = env.reset(seed=seed)
    lower = LowerLevel(OmegaConf.to_object(cfg.motion))
    lower.attach(env, seed)
    recorder = Recorder(path, env, lower)
    for _ in range(decisions):
        action = decide(env, obs)
        recorder.decision(decide.last.tree.export(decide.last.action), action)
        obs, _, terminated, truncated, info = env.step(action)
        recorder.step(env, info, lower)
        if terminated or truncated:
            break
    recorder.close()
    env.close()
    return recorder


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m bida.recording",
        description=__doc__.splitlines()[0],
        epilog="Other arguments are config overrides, e.g. env=highway method=bida checkpoint=DIR",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--decisions", type=int, default=6)
    parser.add_argument("--out", type=Path, required=True, help="the .rrd to write")
    parser.add_argument("--png", type=Path, help="draw one decision here")
    parser.add_argument("--decision", type=int, default=-1, help="which decision to draw")
    args, overrides = parser.parse_known_args(argv)
    from bida.config import compose

    cfg = compose(["method=mcts", *overrides])
    recorder = record_search_episode(cfg, args.out, args.seed, args.decisions)
    print(f"wrote {args.out} ({len(recorder.decisions)} decisions)")
    if args.png is not None:
        from bida.plot.decision import draw_decision

        draw_decision(recorder.decisions[args.decision], args.png)
        print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
