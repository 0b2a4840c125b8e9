"""The closed loop: a decision-maker's meta-actions (2 Hz) through the lattice planner and the MPC
to continuous controls of the ego at every simulation step (20 Hz) of a highway-env scenario.

:class:`LowerLevel` is an :class:`~bida.envs.traffic.EgoController`: attached to a scenario's
ego, it plans when a meta-action sets the ego's target lane / speed and tracks the plan at every
simulation step. A target speed of 0 stops the ego before the next crosswalk stop line ahead of
its front on its route (the scenario's ``road.crosswalk_stops``), where there is one. The others
are predicted as ``motion.prediction`` says: reacting to each candidate (the envs layer's
:class:`~bida.envs.world.forecast.Forecast` on a one-scene world twin of the scene, loaded at
every decision from what the ego observes) or at constant velocity. In a scene without
pedestrians a plan need only keep a fail-safe after the decision period (the planner's
``fail_safe``); pedestrians stop within a vehicle's touching distance, which no prediction here
models, so in a scene with them every plan keeps its clearance for the whole horizon. When no
regular candidate is feasible the ego follows the planner's lane-keeping fallback (comfort or
emergency tier); only when every fallback touches someone within the horizon is the scenario
told (``no_feasible_plan``: an outcome that ends the episode), and the ego brakes along its lane.
The trace counts the plans of each tier.
Every simulation step is recorded (:class:`StepRecord`): the tracking error to the plan, the
controls, the solver status.

``python -m bida.motion closed-loop`` (:mod:`bida.motion.__main__`) runs the rule-based
decision-maker through it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from bida.envs.scenarios.traffic import EgoVehicle
from bida.motion.config import MotionConfig, PredictionKind
from bida.motion.frenet import ReferencePath
from bida.motion.lattice import (
    TIERS,
    FrenetState,
    LatticePlanner,
    PlanResult,
    RoadUsers,
    Trajectory,
    body_heading,
)
from bida.motion.mpc import MPC, MPCResult
from bida.motion.prediction import Asking, Prediction, Reactive, answered
from bida.motion.scene import Ego, HighwayEnvScene, Scene


@dataclass(frozen=True)
class StepRecord:
    """One simulation step of the closed loop: the ego, its reference, the controls."""

    t: float
    x: float
    y: float
    heading: float
    speed: float
    ref_x: float
    ref_y: float
    ref_heading: float
    ref_speed: float
    lateral_error: float  # [m] offset from the time-matched reference point, along its normal
    heading_error: float  # [rad] to the reference's body heading (path direction - slip)
    acceleration: float
    steering: float
    status: str
    fallback: bool
    solve_ms: float


@dataclass
class EpisodeTrace:
    """A closed-loop episode: its outcome, every simulation step, every plan."""

    seed: int
    outcome: str = "error"  # success | collision | timeout | no_feasible_plan
    task_time: float = math.nan
    steps: list[StepRecord] = field(default_factory=list)
    plans: list[Trajectory] = field(default_factory=list)
    plan_ms: list[float] = field(default_factory=list)
    plan_tiers: dict[str, int] = field(default_factory=lambda: dict.fromkeys(TIERS, 0))

    def column(self, name: str) -> np.ndarray:
        return np.array([getattr(r, name) for r in self.steps])


class LowerLevel:
    """Lattice planner + MPC driving the ego of a scene: attach it to a highway-env scenario
    after every reset (:meth:`attach`), or to a batched world's scene (:meth:`attach_scene`)."""

    def __init__(
        self, cfg: MotionConfig, planner: LatticePlanner | None = None, mpc: MPC | None = None
    ) -> None:
        """`planner`, `mpc`: built from `cfg` when not given (the batched lower level shares
        one planner and one solver among its scenes)."""
        self.cfg = cfg
        self.planner = LatticePlanner(cfg.lattice) if planner is None else planner
        self.mpc = MPC(cfg.mpc) if mpc is None else mpc
        self.steps = np.arange(cfg.mpc.horizon + 1) * cfg.mpc.dt
        self.trace = EpisodeTrace(seed=-1)

    def attach(self, env: gym.Env, seed: int = -1) -> None:
        """Take over the ego of `env`'s current episode; start a fresh trace."""
        env.unwrapped.vehicle.controller = self
        self.attach_scene(HighwayEnvScene(env.unwrapped), seed)

    def attach_scene(self, scene: Scene, seed: int = -1) -> None:
        """Drive the ego of `scene` from now on; start a fresh trace."""
        self.scene = scene
        self.paths: dict[object, tuple[ReferencePath, np.ndarray]] = {}
        self.plan: Trajectory | None = None
        self.last_plan: PlanResult | None = None
        self.previous = (0.0, 0.0)
        self.mpc.reset()
        self.trace = EpisodeTrace(seed=seed)

    # --- the decision rate ---------------------------------------------------------------
    def decide(self, ego: EgoVehicle | None = None) -> None:
        """Plan for the meta-action just taken; report when nothing is feasible (`ego`: the
        highway-env vehicle calling, read through the scene)."""
        answered(self.deciding())

    def deciding(self) -> Asking[None]:
        """:meth:`decide`, asking for the planner's predictions (``LatticePlanner.planning``;
        the trace's plan time is then that of every scene planned with it)."""
        scene, now = self.scene, self.scene.ego()
        path, lateral, lines = self._path()
        start_state = self._start_state(now, path)
        start = time.perf_counter()
        users, prediction = self._road_users()
        result = yield from self.planner.planning(
            path,
            start_state,
            0.0,
            now.target_speed,
            users,
            (now.length, now.width),
            lateral=lateral,
            time=scene.time,
            stop=self._stop_line(lines, start_state.s + now.length / 2, now.target_speed),
            lane_offset=self._lane_offset(now, path),
            prediction=prediction,
            continuing=self._continuing(scene.time),
            commit=None if scene.pedestrians else scene.decision_period,
            edges=scene.road_edges(),
        )
        self.trace.plan_ms.append(1e3 * (time.perf_counter() - start))
        self.trace.plan_tiers[result.tier] += 1
        self.last_plan = result
        self.plan = result.trajectory
        if result.feasible:
            self.trace.plans.append(result.trajectory)
        else:
            scene.report_no_feasible_plan()

    def _continuing(self, now: float) -> float | None:
        """What is left [s] of the regular plan's manoeuvre under way (None: none is)."""
        last = self.last_plan
        if last is None or last.tier != "regular" or last.end_time <= now:
            return None
        return last.end_time - now

    @staticmethod
    def _stop_line(lines: np.ndarray, front: float, target_speed: float) -> float | None:
        """At target speed 0, the first stop line at or ahead of the ego's `front` [m along the
        path]; None otherwise or when every line is behind it."""
        ahead = lines[lines >= front - 1e-6]
        return float(ahead[0]) if target_speed <= 0 and len(ahead) else None

    def _path(self) -> tuple[ReferencePath, bool, np.ndarray]:
        """The reference path of the current decision, whether lateral offsets are sampled (the
        target lane's centreline on the highway, the ego's route at the T) and the sorted
        crosswalk stop lines along it [m]."""
        lanes, lateral = self.scene.reference_lanes()
        key = tuple(lanes)
        if key not in self.paths:
            spacing = self.cfg.lattice.path_spacing
            path = ReferencePath.from_lanes([self.scene.lane(i) for i in lanes], spacing)
            self.paths[key] = path, self._stop_lines(lanes)
        path, lines = self.paths[key]
        return path, lateral, lines

    def _stop_lines(self, lanes: list) -> np.ndarray:
        """Arc lengths [m] of the crosswalk stop lines on `lanes` joined end to end (none on a
        road without crosswalks)."""
        stops = self.scene.crosswalk_stops
        lines, offset = [], 0.0
        for index in lanes:
            lines += [offset + stop for _, stop in stops.get(index, [])]
            offset += self.scene.lane(index).length
        return np.sort(np.array(lines, dtype=float))

    def _start_state(self, ego: Ego, path: ReferencePath) -> FrenetState:
        """Replan from the previous plan while the ego is close to it (a continuous reference),
        else from the ego's measured state."""
        t = self.scene.time
        if self.plan is not None:
            p = self.plan.at(t)
            if np.hypot(p["x"] - ego.x, p["y"] - ego.y) <= self.cfg.lattice.replan_tolerance:
                return FrenetState.from_cartesian(
                    path, p["x"], p["y"], p["heading"], p["v"], p["acceleration"], p["curvature"]
                )
        beta = np.arctan(0.5 * np.tan(self.previous[1]))
        return FrenetState.from_cartesian(
            path,
            ego.x,
            ego.y,
            ego.heading,
            ego.speed,
            self.previous[0],
            float(np.sin(beta) / (ego.length / 2)),
        )

    def _lane_offset(self, ego: Ego, path: ReferencePath) -> float:
        """Offset [m] from `path` of the centre of the lane the ego is on, beside the ego."""
        lane = self.scene.lane(ego.lane)
        along, _ = lane.local_coordinates(np.array([ego.x, ego.y]))
        return path.project(*lane.position(along, 0.0))[1]

    def _road_users(self) -> tuple[RoadUsers, Prediction | None]:
        """The others now and their prediction (None: constant velocity)."""
        if self.cfg.prediction != PredictionKind.interactive:
            return RoadUsers(*self.scene.road_users().T), None
        forecast = self.scene.forecast()
        keep = forecast.present
        now = [a[keep].numpy() for a in (*forecast.now(), forecast.length, forecast.width)]
        return RoadUsers(*now), Reactive(forecast, self.planner.t, self.cfg.forecast_dt)

    # --- the simulation rate -------------------------------------------------------------
    def control(
        self, ego: EgoVehicle | None = None, hold: float | None = None
    ) -> tuple[float, float]:
        """The MPC's controls for this simulation step (its fallback without a plan; `hold`:
        the fallback's lane-keeping steering, the scene's when not given)."""
        scene, now = self.scene, self.scene.ego()
        t, period = scene.time, scene.simulation_period
        state = np.array([now.x, now.y, now.heading, now.speed], dtype=float)
        hold = scene.hold_steering() if hold is None else hold
        if self.plan is None:
            result = self.mpc.fallback(state, self.previous, hold, period, "no plan")
        else:
            result = self.mpc.solve(
                state,
                self.plan.reference(t + self.steps, now.length),
                self.previous,
                period=period,
                hold_steering=hold,
            )
        self._record(t, state, result, now.length)
        self.previous = (result.acceleration, result.steering)
        return self.previous

    def _record(self, t: float, state: np.ndarray, result: MPCResult, length: float) -> None:
        if self.plan is not None:
            ref = self.plan.at(t)
            ref["heading"] = body_heading(ref, length)
        else:
            ref = dict(zip(("x", "y", "heading", "v"), state, strict=True))
        dx, dy = state[0] - ref["x"], state[1] - ref["y"]
        lateral = -np.sin(ref["heading"]) * dx + np.cos(ref["heading"]) * dy
        heading = (state[2] - ref["heading"] + np.pi) % (2 * np.pi) - np.pi
        self.trace.steps.append(
            StepRecord(
                t=t,
                x=float(state[0]),
                y=float(state[1]),
                heading=float(state[2]),
                speed=float(state[3]),
                ref_x=float(ref["x"]),
                ref_y=float(ref["y"]),
                ref_heading=float(ref["heading"]),
                ref_speed=float(ref["v"]),
                lateral_error=float(lateral),
                heading_error=float(heading),
                acceleration=result.acceleration,
                steering=result.steering,
                status=result.status,
                fallback=result.fallback,
                solve_ms=1e3 * result.solve_time,
            )
        )


Decider = Callable[[gym.Env], int]


def run_episode(env: gym.Env, decide: Decider, lower: LowerLevel, seed: int) -> EpisodeTrace:
    """One seeded episode: `decide(env)` picks the meta-action at the decision rate, `lower`
    drives the ego at the simulation rate."""
    env.reset(seed=seed)
    lower.attach(env, seed)
    info: dict = {}
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(decide(env))
        done = terminated or truncated
    trace = lower.trace
    trace.task_time = float(info["task_time"]) if info["success"] else math.nan
    trace.outcome = (
        "collision"
        if info["crashed"]
        else "success"
        if info["success"]
        else "no_feasible_plan"
        if info["no_feasible_plan"]
        else "timeout"
    )
    return trace


def summarize(traces: list[EpisodeTrace]) -> dict[str, float]:
    """Outcome counts, mean task time of the successes, tracking error and solver figures."""
    outcomes = [t.outcome for t in traces]
    times = [t.task_time for t in traces if t.outcome == "success"]
    lateral = np.abs(np.concatenate([t.column("lateral_error") for t in traces]))
    heading = np.abs(np.concatenate([t.column("heading_error") for t in traces]))
    solve = np.concatenate([t.column("solve_ms") for t in traces])
    plan = np.concatenate([t.plan_ms for t in traces])
    summary = {
        k: outcomes.count(k) for k in ("success", "collision", "timeout", "no_feasible_plan")
    }
    summary.update(
        episodes=len(traces),
        mean_task_time_s=float(np.mean(times)) if times else math.nan,
        lateral_error_rms_m=float(np.sqrt(np.mean(lateral**2))),
        lateral_error_p99_m=float(np.percentile(lateral, 99)),
        lateral_error_max_m=float(lateral.max()),
        heading_error_rms_rad=float(np.sqrt(np.mean(heading**2))),
        heading_error_max_rad=float(heading.max()),
        mpc_fallbacks=int(sum(t.column("fallback").sum() for t in traces)),
        **{f"plans_{tier}": sum(t.plan_tiers[tier] for t in traces) for tier in TIERS},
        mpc_p50_ms=float(np.percentile(solve, 50)),
        mpc_p99_ms=float(np.percentile(solve, 99)),
        plan_p50_ms=float(np.percentile(plan, 50)),
        plan_p99_ms=float(np.percentile(plan, 99)),
    )
    return summary
