"""Frenet lattice planner (Werling et al. 2010): the lower level's trajectory for a meta-action.

From the ego's Frenet state on a :class:`~bida.motion.frenet.ReferencePath` it samples end states
(lateral offset around the target, end time, end speed around the target speed and, behind a
slower leader on the path, around the leader's: following), joins them with
quintic lateral ``d(t)`` and quartic longitudinal ``s(t)`` polynomials (velocity keeping), holds
each end state to a common horizon, and maps every candidate to Cartesian coordinates at once
(arrays ``[candidates, times]``). Given a stop line, quintic ``s(t)`` stops short of it are
sampled too (position keeping), and candidates crossing it are rejected. Candidates over the
speed, acceleration, curvature or lateral acceleration limits, within ``safety_margin`` of
another road user's predicted pose at the same time (:mod:`bida.motion.prediction`: constant
velocity, or reacting to each candidate), or within ``road_edge_margin`` of the carriageway's
edges, are rejected; the cheapest of the rest (jerk, end
time, deviation from the target, proximity) is the plan. Given the time of the next replan (the
decision period), a candidate that meets someone only after it is kept when it has a fail-safe
(Pek and Althoff 2018): braking at ``comfort_decel`` from then on meets no one but its followers,
the others at constant velocity (a fail-safe does not count on anyone braking for it).
The decision level's meta-action holds its speed until the next decision; the plan does too, as
long as it can still brake for what is ahead.

When none is left, the fallback: lane-keeping candidates (the target lane's or the ego's own)
that hold the speed or brake to a stop (``fallback_decels``), checked against every road user,
followers included when their prediction reacts to the ego (a hard stop on a highway is itself
a hazard), and the road's edges, and ranked by time to collision: the first that touches
nobody within the horizon, comfort tiers before emergency ones (``comfort_decel``). Only when
every one of them touches someone is nothing feasible.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np
import torch

from bida.motion.config import LatticeConfig
from bida.motion.frenet import ReferencePath
from bida.motion.prediction import Asking, ConstantVelocity, Prediction, Request, answered

CHECKS = (
    "speed",
    "acceleration",
    "curvature",
    "lateral_acceleration",
    "collision",
    "stop_line",
    "road_edge",
)
TIERS = ("regular", "comfort", "emergency", "none")
"""How a plan was found: a regular candidate, a fallback braking within comfort, an emergency
one, or none at all (no feasible plan)."""


@dataclass(frozen=True)
class FrenetState:
    """Arc length, offset and their first two time derivatives."""

    s: float
    s_dot: float
    s_ddot: float
    d: float
    d_dot: float
    d_ddot: float

    @classmethod
    def from_cartesian(
        cls,
        path: ReferencePath,
        x: float,
        y: float,
        heading: float,
        speed: float,
        acceleration: float,
        curvature: float,
    ) -> FrenetState:
        """The Frenet state of a Cartesian one (path curvature change along s neglected)."""
        s, d = path.project(x, y)
        _, _, psi, kappa = path.sample(np.array(s))
        phi = heading - float(psi)
        scale = 1.0 - float(kappa) * d
        s_dot = speed * np.cos(phi) / scale
        normal_accel = speed**2 * curvature
        return cls(
            s=s,
            s_dot=float(s_dot),
            s_ddot=float((acceleration * np.cos(phi) - normal_accel * np.sin(phi)) / scale),
            d=d,
            d_dot=float(speed * np.sin(phi)),
            d_ddot=float(
                acceleration * np.sin(phi)
                + normal_accel * np.cos(phi)
                - float(kappa) * scale * s_dot**2
            ),
        )


@dataclass(frozen=True)
class RoadUsers:
    """The other road users at planning time, as arrays ``[M]``; they keep their velocity."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray

    @classmethod
    def none(cls) -> RoadUsers:
        empty = np.zeros(0)
        return cls(empty, empty, empty, empty, empty, empty)

    def __len__(self) -> int:
        return len(self.x)

    def constant_velocity(self, times: np.ndarray) -> ConstantVelocity:
        """Their constant-velocity prediction at `times` [s from now]."""
        return ConstantVelocity(self.x, self.y, self.heading, self.speed, times)


@dataclass(frozen=True)
class Trajectory:
    """A time-stamped plan: ``t`` [s] (absolute), pose, speed, curvature, acceleration."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    v: np.ndarray
    curvature: np.ndarray
    acceleration: np.ndarray

    def at(self, t: np.ndarray | float) -> dict[str, np.ndarray]:
        """Every field linearly interpolated at times `t` (held at the ends)."""
        names = ("x", "y", "heading", "v", "curvature", "acceleration")
        return {n: np.interp(t, self.t, getattr(self, n)) for n in names}

    def reference(self, times: np.ndarray, length: float) -> np.ndarray:
        """``[len(times), 4]`` rows (x, y, body heading, v): what the MPC tracks. The body
        heading of highway-env's bicycle (vehicle `length`) is the path's direction minus the
        slip angle, ``asin(curvature * length / 2)``."""
        p = self.at(times)
        return np.stack([p["x"], p["y"], body_heading(p, length), p["v"]], axis=1)


def body_heading(point: dict[str, np.ndarray], length: float) -> np.ndarray:
    """Heading of a bicycle of `length` whose centre moves along `point`'s direction with its
    curvature (highway-env: ``curvature = sin(beta) / (length / 2)``)."""
    slip = np.arcsin(np.clip(point["curvature"] * length / 2, -1.0, 1.0))
    return point["heading"] - slip


@dataclass(frozen=True)
class PlanResult:
    """The chosen trajectory, or ``None`` when no candidate passed every check: neither a
    regular one nor a fallback (`tier`, one of :data:`TIERS`). `rejected` counts the regular
    candidates failing each check."""

    trajectory: Trajectory | None
    cost: float
    candidates: int
    rejected: dict[str, int] = field(default_factory=dict)
    tier: str = "regular"
    end_time: float = float("nan")
    """when the chosen candidate's lateral manoeuvre ends [s, on the plan's clock]"""

    @property
    def feasible(self) -> bool:
        return self.trajectory is not None


def _polynomial(coeffs: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """Value and first three derivatives of ``sum_i c_i tau^i`` (coeffs ``[C, 6]``, tau
    ``[C, K]``)."""
    c = [coeffs[:, i : i + 1] for i in range(6)]
    p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
    dp = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
    ddp = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
    dddp = 6 * c[3] + tau * (24 * c[4] + tau * 60 * c[5])
    return p, dp, ddp, dddp


def quintic(p0: float, v0: float, a0: float, p1: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Coefficients ``[C, 6]`` from (p0, v0, a0) to (p1, 0, 0) in time T."""
    dp = p1 - (p0 + v0 * T + 0.5 * a0 * T**2)
    dv = -(v0 + a0 * T)
    da = -a0
    c3 = (10 * dp - 4 * dv * T + 0.5 * da * T**2) / T**3
    c4 = (-15 * dp + 7 * dv * T - da * T**2) / T**4
    c5 = (6 * dp - 3 * dv * T + 0.5 * da * T**2) / T**5
    one = np.ones_like(T)
    return np.stack([p0 * one, v0 * one, 0.5 * a0 * one, c3, c4, c5], axis=1)


def quartic(p0: float, v0: float, a0: float, v1: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Coefficients ``[C, 6]`` (last one 0) from (p0, v0, a0) to speed v1, acceleration 0."""
    dv = v1 - (v0 + a0 * T)
    da = -a0
    c3 = (3 * dv - da * T) / (3 * T**2)
    c4 = (-2 * dv + da * T) / (4 * T**3)
    one = np.ones_like(T)
    return np.stack([p0 * one, v0 * one, 0.5 * a0 * one, c3, c4, 0 * one], axis=1)


def _behind(dx, dy, heading, width, ego_width: float) -> np.ndarray:
    """Whether road users of `width` at offsets (dx, dy) from an ego heading `heading` are behind
    it and overlap it sideways (arrays broadcast)."""
    ahead = dx * np.cos(heading) + dy * np.sin(heading)
    side = -dx * np.sin(heading) + dy * np.cos(heading)
    return (ahead < 0) & (np.abs(side) < (ego_width + width) / 2)


def _circles(
    x: torch.Tensor, y: torch.Tensor, heading: torch.Tensor, offsets: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Centres ``[..., n]`` of the covering circles of bodies at (x, y, heading) ``[...]``,
    `offsets` along their heading (broadcast against ``[..., n]``)."""
    return (
        x[..., None] + torch.cos(heading)[..., None] * offsets,
        y[..., None] + torch.sin(heading)[..., None] * offsets,
    )


def _grid(*sizes: int) -> tuple[np.ndarray, ...]:
    """Flat indices of every combination of ``range(size)`` for each of `sizes`."""
    return tuple(a.ravel() for a in np.meshgrid(*map(np.arange, sizes), indexing="ij"))


@dataclass(frozen=True)
class _Candidates:
    """End states ``[C]`` of candidate trajectories: the lateral quintic's end offset and time,
    the longitudinal polynomial (coefficients ``[C, 6]``, its end time, the speed held after)."""

    d1: np.ndarray
    lateral_time: np.ndarray
    s_coeffs: np.ndarray
    longitudinal_time: np.ndarray
    hold_speed: np.ndarray
    longitudinal_index: np.ndarray  # which longitudinal end state

    @classmethod
    def paired(cls, offsets: np.ndarray, longitudinal: tuple) -> _Candidates:
        """Every end offset with every longitudinal end state (coefficients, end times, held
        speeds); the lateral manoeuvre takes as long as the longitudinal one."""
        coeffs, times, hold = longitudinal
        k, j = _grid(len(offsets), len(times))
        return cls(offsets[k], times[j], coeffs[j], times[j], hold[j], j)

    @classmethod
    def crossed(
        cls, offsets: np.ndarray, lateral_times: np.ndarray, longitudinal: tuple
    ) -> _Candidates:
        """Every lateral end state (`offsets` x `lateral_times`) with every longitudinal one."""
        coeffs, times, hold = longitudinal
        k, i, j = _grid(len(offsets), len(lateral_times), len(times))
        return cls(offsets[k], lateral_times[i], coeffs[j], times[j], hold[j], j)

    def __len__(self) -> int:
        return len(self.d1)

    def take(self, index: np.ndarray) -> _Candidates:
        """The candidates at `index`."""
        return _Candidates(*(getattr(self, f.name)[index] for f in fields(self)))


class _Scene(NamedTuple):
    """What one planning call checks its candidates against and ranks them by."""

    path: ReferencePath
    start: FrenetState
    target_offset: float
    goal: float  # the target speed, capped for the curves ahead [m/s]
    users: RoadUsers
    prediction: Prediction
    ego_size: tuple[float, float]
    time: float
    commit: float | None  # the next replan [s from now]: fail-safe candidates after it
    edges: tuple[float, float] | None  # the carriageway's offsets from the path [m]


@dataclass(frozen=True)
class _Paths:
    """Candidate trajectories as arrays ``[C, K]`` at the planner's times `t` ``[K]``: arc
    length and its rate, offset and heading relative to the path, pose, speed, curvature,
    acceleration, the polynomials' jerks."""

    s: np.ndarray
    s_dot: np.ndarray
    s_ddot: np.ndarray
    d: np.ndarray
    yaw: np.ndarray  # heading relative to the path's direction
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    v: np.ndarray
    curvature: np.ndarray
    accel: np.ndarray
    lateral_jerk: np.ndarray
    longitudinal_jerk: np.ndarray
    t: np.ndarray

    def trajectory(self, k: int, start: float) -> Trajectory:
        """Candidate `k` time-stamped from `start` [s]."""
        return Trajectory(
            start + self.t,
            self.x[k],
            self.y[k],
            self.heading[k],
            self.v[k],
            self.curvature[k],
            self.accel[k],
        )


class LatticePlanner:
    """Samples, checks and ranks candidate trajectories along a reference path."""

    def __init__(self, cfg: LatticeConfig) -> None:
        self.cfg = cfg
        steps = int(round(cfg.horizon / cfg.dt))
        self.t = np.arange(steps + 1) * cfg.dt

    def plan(self, *args, **kwargs) -> PlanResult:
        """:meth:`planning`'s plan, its predictions asked on the spot."""
        return answered(self.planning(*args, **kwargs))

    def planning(
        self,
        path: ReferencePath,
        start: FrenetState,
        target_offset: float,
        target_speed: float,
        users: RoadUsers,
        ego_size: tuple[float, float],
        *,
        lateral: bool = True,
        time: float = 0.0,
        stop: float | None = None,
        lane_offset: float | None = None,
        prediction: Prediction | None = None,
        continuing: float | None = None,
        commit: float | None = None,
        edges: tuple[float, float] | None = None,
    ) -> Asking[PlanResult]:
        """The cheapest feasible trajectory from `start` towards offset `target_offset` [m] on
        `path` at `target_speed` [m/s]; `lateral=False` keeps to the target offset only
        (longitudinal decisions). Time stamps start at `time`.

        `stop` [m along `path`] is a line the ego's front must not pass: stops short of it
        (``stop_margin`` + ``stop_offsets``) are sampled besides velocity keeping, and every
        candidate crossing it is rejected. `users` are predicted by `prediction` (constant
        velocity when None). When no candidate passes, the plan is the fallback (see the
        module): lane keeping to `target_offset` or to `lane_offset` (the centre of the lane
        the ego is on, where it differs), the line disregarded.

        `continuing` [s] is what is left of the manoeuvre under way (the previous plan's
        ``end_time`` minus `time`): sampled beside ``end_times``, so that a replan can finish
        it on time instead of starting it over (receding-horizon replanning is then time
        consistent: the previous plan's remainder is a candidate).

        `commit` [s] is when the next plan replaces this one (the decision period): with
        ``fail_safe``, a candidate that meets someone only after it is kept when braking from
        then on at ``comfort_decel`` along its path meets no one but its followers, the others
        at constant velocity (None: the whole horizon is checked as it is).

        `edges` (lower, upper) [m] are the carriageway's edges as offsets from `path`:
        candidates on which a corner of the ego leaves them are rejected (None: not checked).

        It asks for its predictions: each :class:`~bida.motion.prediction.Request` is yielded and
        its answer sent back (:meth:`plan` answers on the spot; the batched lower level answers
        many scenes' requests at once)."""
        cfg = self.cfg
        prediction = users.constant_velocity(self.t) if prediction is None else prediction
        offsets = target_offset + (np.asarray(cfg.lateral_offsets) if lateral else np.zeros(1))
        goal = min(target_speed, self.curve_speed(path, start.s, max(start.s_dot, target_speed)))
        v0 = max(start.s_dot, 0.0)
        end_times = np.asarray(cfg.end_times, dtype=float)
        # the quickest stop, v0 (1 - t / T)^2, never reverses: a stopped ego stays put
        a0 = max(start.s_ddot, -2.0 * v0 / end_times.min())
        sampled = end_times
        if continuing is not None and continuing >= cfg.dt - 1e-9:
            remaining = round(continuing / cfg.dt) * cfg.dt
            if np.abs(end_times - remaining).min() > 1e-9:
                sampled = np.append(end_times, remaining)
        around = np.array([goal])
        leader = (
            self._leader_speed(path, start, target_offset, users, ego_size[1])
            if cfg.follow_leader
            else None
        )
        if leader is not None and leader < goal:
            around = np.array([goal, leader])
        speeds = around[:, None] + np.asarray(cfg.speed_offsets)
        speeds = np.unique(np.clip(speeds, 0.0, cfg.max_speed))
        T, v1 = (a.ravel() for a in np.meshgrid(sampled, speeds, indexing="ij"))
        reach = np.asarray(cfg.accel_limits) * cfg.speed_reach
        v1 = np.clip(v1, v0 + reach[0] * T, v0 + reach[1] * T)
        longitudinal = [(quartic(start.s, v0, a0, v1, T), T, v1)]
        limit = np.inf
        if stop is not None:
            limit = stop - ego_size[0] / 2
            before = cfg.stop_margin + np.asarray(cfg.stop_offsets)
            T, s1 = (a.ravel() for a in np.meshgrid(sampled, limit - before, indexing="ij"))
            s1 = np.maximum(s1, start.s)
            longitudinal.append((quintic(start.s, v0, a0, s1, T), T, np.zeros_like(T)))
        regular = _Candidates.paired(
            offsets, tuple(np.concatenate(parts) for parts in zip(*longitudinal, strict=True))
        )
        commit = commit if cfg.fail_safe else None
        scene = _Scene(
            path, start, target_offset, goal, users, prediction, ego_size, time, commit, edges
        )
        result = yield from self._best(regular, limit, scene)
        if result.feasible:
            return result
        lanes = np.array([target_offset])
        if lane_offset is not None and abs(lane_offset - target_offset) > cfg.lane_tolerance:
            lanes = np.array([target_offset, lane_offset])
        fallback = yield from self._fallback(
            _Candidates.crossed(lanes, end_times, self._braking(start.s, v0)), scene
        )
        return PlanResult(
            fallback.trajectory,
            fallback.cost,
            len(regular),
            result.rejected,
            tier=fallback.tier,
        )

    def _braking(self, s0: float, v0: float) -> tuple[np.ndarray, ...]:
        """Longitudinal fallbacks (coefficients, end times, held speeds): hold `v0`, or brake to
        a stop with each of ``fallback_decels``."""
        decel = np.asarray(self.cfg.fallback_decels, dtype=float)
        braking = decel < 0
        coeffs = np.zeros((len(decel), 6))
        coeffs[:, 0], coeffs[:, 1], coeffs[:, 2] = s0, v0, decel / 2
        end = np.where(braking, v0 / -np.where(braking, decel, -1.0), self.cfg.horizon)
        return coeffs, end, np.where(braking, 0.0, v0)

    def _best(self, c: _Candidates, limit: float, scene: _Scene) -> Asking[PlanResult]:
        """Maps candidates `c` to Cartesian trajectories, checks them (the ego's centre stays
        at or before arc length `limit`, and ends near it: ``w_stop_gap``) and picks the
        cheapest that passes."""
        cfg = self.cfg
        paths = self._trajectories(c, scene)
        clearance = yield from self._clearance(paths, scene, followers=not cfg.ignore_followers)
        failed = self._kinematics(paths)
        touching = self._touching(paths, clearance)
        failed["collision"] = touching
        failed["stop_line"] = paths.s > limit + 1e-6
        failed["road_edge"] = self._off_road(paths, scene, cfg.road_edge_margin)
        failed = {k: m.any(axis=1) for k, m in failed.items()}
        if scene.commit is not None:
            failed["collision"] = yield from self._without_fail_safe(c, touching, scene)
        ok = ~np.logical_or.reduce(list(failed.values()))
        rejected = {k: int(m.sum()) for k, m in failed.items()}
        if not ok.any():
            return PlanResult(None, float("inf"), len(c), rejected)
        cost = self._cost(c, paths, clearance, scene)
        if np.isfinite(limit):
            gap = np.maximum(limit - cfg.stop_margin - paths.s[:, -1], 0.0)
            cost = cost + cfg.w_stop_gap * gap**2
        k = int(np.argmin(np.where(ok, cost, np.inf)))
        return PlanResult(
            paths.trajectory(k, scene.time),
            float(cost[k]),
            len(c),
            rejected,
            end_time=scene.time + float(c.lateral_time[k]),
        )

    @staticmethod
    def _off_road(p: _Paths, scene: _Scene, margin: float = 0.0) -> np.ndarray:
        """``[C, K]``: a corner of the ego within `margin` of the scene's road edges, or beyond."""
        if scene.edges is None:
            return np.zeros(p.d.shape, dtype=bool)
        length, width = scene.ego_size
        reach = width / 2 * np.abs(np.cos(p.yaw)) + length / 2 * np.abs(np.sin(p.yaw)) + margin
        return (p.d - reach < scene.edges[0]) | (p.d + reach > scene.edges[1])

    def _touching(self, p: _Paths, clearance: np.ndarray) -> np.ndarray:
        """``[C, K]``: the moving ego (faster than ``standstill_speed``) within
        ``safety_margin`` of a road user."""
        return (p.v > self.cfg.standstill_speed) & (clearance < self.cfg.safety_margin)

    def _without_fail_safe(
        self, c: _Candidates, touching: np.ndarray, scene: _Scene
    ) -> Asking[np.ndarray]:
        """``[C]``: of candidates `c` touching someone as ``[C, K]`` says, those that do before
        the commit time, or after it and again when they brake from the commit time on (their
        fail-safe). The fail-safe must not count on anyone braking for it, so the others keep
        their velocity in its check (the scene's own prediction where that is constant
        velocity); behind a braking ego, keeping the distance is the follower's part (as in
        RSS), so it is checked against everyone but the ego's followers."""
        late = self.t > scene.commit + 1e-9
        unsafe = touching[:, ~late].any(axis=1)
        check = np.flatnonzero(~unsafe & touching[:, late].any(axis=1))
        if len(check):
            braked = self._trajectories(c.take(check), scene, brake_after=scene.commit)
            alone = scene
            if scene.prediction.reacts:
                alone = scene._replace(prediction=scene.users.constant_velocity(self.t))
            braked_clearance = yield from self._clearance(
                braked, alone, followers=False, following=False
            )
            unsafe[check] = self._touching(braked, braked_clearance).any(axis=1)
        return unsafe

    def _fallback(self, c: _Candidates, scene: _Scene) -> Asking[PlanResult]:
        """The fallback among `c` within the kinematic limits: the latest first contact with
        any road user, then comfort before emergency braking, then cost; `tier` "none" when
        every one touches someone. When the prediction reacts to the ego, followers count and
        so do contacts with a standing ego (the others would have stopped); at constant
        velocity neither does (they would not have). Leaving the road is a contact too.

        Their braking is checked along the path: the hardest brakes at the acceleration limit
        itself, and a lane keeping that returns the ego to its lane's centre while it brakes
        adds its lateral deceleration to the ego's (0.1-0.2 m/s^2 measured mid lane change),
        which would reject every emergency plan exactly where one is needed; the MPC brakes at
        its own bound and lags that reference by centimetres."""
        cfg = self.cfg
        reacts = scene.prediction.reacts
        paths = self._trajectories(c, scene)
        clearance = yield from self._clearance(paths, scene, followers=reacts)
        kinematics = self._kinematics(paths, along_path=True)
        ok = ~np.logical_or.reduce([m.any(axis=1) for m in kinematics.values()])
        touching = (clearance < 0.0) & (reacts | (paths.v > cfg.standstill_speed))
        touching |= self._off_road(paths, scene)
        ttc = np.where(touching.any(axis=1), self.t[touching.argmax(axis=1)], np.inf)
        decel = np.asarray(cfg.fallback_decels, dtype=float)[c.longitudinal_index]
        emergency = decel < cfg.comfort_decel
        cost = self._cost(c, paths, clearance, scene)
        k = int(np.lexsort((cost, emergency, -np.where(ok, ttc, -1.0)))[0])
        if not ok[k] or np.isfinite(ttc[k]):
            return PlanResult(None, float("inf"), len(c), tier="none")
        tier = "emergency" if emergency[k] else "comfort"
        return PlanResult(paths.trajectory(k, scene.time), float(cost[k]), len(c), tier=tier)

    def _trajectories(
        self, c: _Candidates, scene: _Scene, brake_after: float | None = None
    ) -> _Paths:
        """Candidates `c` from the scene's start as Frenet and Cartesian arrays ``[C, K]``;
        with `brake_after` [s], each brakes from then on at ``comfort_decel`` to a stop."""
        path, start = scene.path, scene.start
        t = self.t[None, :]
        lateral_time, longitudinal_time = c.lateral_time[:, None], c.longitudinal_time[:, None]
        d, d_dot, d_ddot, d_jerk = _polynomial(
            quintic(start.d, start.d_dot, start.d_ddot, c.d1, c.lateral_time),
            np.minimum(t, lateral_time),
        )
        tau = np.minimum(t, longitudinal_time)
        s, s_dot, s_ddot, s_jerk = _polynomial(c.s_coeffs, tau)
        s = s + c.hold_speed[:, None] * (t - tau)
        s_ddot = np.where(t <= longitudinal_time, s_ddot, 0.0)  # held: no acceleration
        if brake_after is not None:
            s, s_dot, s_ddot = self._braked(s, s_dot, s_ddot, brake_after)
        x, y, heading, yaw, v, curvature, accel = self._cartesian(
            path, s, s_dot, s_ddot, d, d_dot, d_ddot
        )
        lateral_jerk = np.where(t <= lateral_time, d_jerk, 0.0)
        longitudinal_jerk = np.where(t <= longitudinal_time, s_jerk, 0.0)
        return _Paths(
            s,
            s_dot,
            s_ddot,
            d,
            yaw,
            x,
            y,
            heading,
            v,
            curvature,
            accel,
            lateral_jerk,
            longitudinal_jerk,
            self.t,
        )

    def _braked(self, s, s_dot, s_ddot, after: float) -> tuple[np.ndarray, ...]:
        """Arc length, speed and acceleration ``[C, K]`` braking at ``comfort_decel`` to a stop
        from time `after` [s] on (as they are before it)."""
        k = int(round(after / self.cfg.dt))
        brake = -self.cfg.comfort_decel
        s0, v0 = s[:, k : k + 1], s_dot[:, k : k + 1]
        tau = np.minimum(self.t[k:][None, :] - self.t[k], v0 / max(brake, 1e-9))
        s, s_dot, s_ddot = s.copy(), s_dot.copy(), s_ddot.copy()
        s[:, k:] = s0 + v0 * tau - 0.5 * brake * tau**2
        s_dot[:, k:] = np.maximum(v0 - brake * tau, 0.0)
        s_ddot[:, k:] = np.where(s_dot[:, k:] > 0, -brake, 0.0)
        return s, s_dot, s_ddot

    def _kinematics(self, p: _Paths, along_path: bool = False) -> dict[str, np.ndarray]:
        """``[C, K]`` masks of the speed, acceleration, curvature and lateral-acceleration
        limits broken; the acceleration is the ego's (its speed's rate), or with `along_path`
        the arc length's (the profile a fallback brakes by)."""
        cfg = self.cfg
        fast = p.v > cfg.low_speed
        accel = p.s_ddot if along_path else p.accel
        return {
            "speed": (p.v > cfg.max_speed + 1e-6) | (p.s_dot < -1e-3),
            "acceleration": (accel < cfg.accel_limits[0] - 1e-6)
            | (accel > cfg.accel_limits[1] + 1e-6),
            "curvature": fast & (np.abs(p.curvature) > cfg.max_curvature),
            "lateral_acceleration": fast & (p.v**2 * np.abs(p.curvature) > cfg.max_lateral_accel),
        }

    def _cost(self, c: _Candidates, p: _Paths, clearance: np.ndarray, scene: _Scene) -> np.ndarray:
        """Each candidate's cost ``[C]``: jerk, manoeuvre time, end offset and speed, proximity."""
        cfg, dt = self.cfg, self.cfg.dt
        proximity = np.exp(-np.maximum(clearance, 0.0) / cfg.proximity_scale).sum(axis=1) * dt
        return (
            cfg.w_lateral_jerk * (p.lateral_jerk**2).sum(axis=1) * dt
            + cfg.w_longitudinal_jerk * (p.longitudinal_jerk**2).sum(axis=1) * dt
            + cfg.w_time * np.maximum(c.lateral_time, np.minimum(c.longitudinal_time, cfg.horizon))
            + cfg.w_lateral_offset * (c.d1 - scene.target_offset) ** 2
            + cfg.w_speed * (c.hold_speed - scene.goal) ** 2
            + cfg.w_proximity * proximity
        )

    @staticmethod
    def _leader_speed(
        path: ReferencePath,
        start: FrenetState,
        target_offset: float,
        users: RoadUsers,
        ego_width: float,
    ) -> float | None:
        """Speed along `path` [m/s] of the nearest road user ahead of the ego whose body overlaps
        the ego's corridor at `target_offset`, None when there is none."""
        if not len(users):
            return None
        s, d = path.project_points(users.x, users.y)
        ahead = s - start.s
        leading = (ahead > 0) & (np.abs(d - target_offset) < (ego_width + users.width) / 2)
        if not leading.any():
            return None
        k = int(np.argmin(np.where(leading, ahead, np.inf)))
        _, _, psi, _ = path.sample(np.array(s[k]))
        return max(float(users.speed[k] * np.cos(users.heading[k] - psi)), 0.0)

    def curve_speed(self, path: ReferencePath, s0: float, speed: float) -> float:
        """The highest speed at `s0` from which every curve within reach of the horizon is
        taken with ``curve_lateral_accel`` after braking to it at ``curve_braking``: the ego
        approaches a curve at speed and slows down before it, instead of crawling from the
        moment it comes into reach."""
        cfg = self.cfg
        reach = (path.s >= s0) & (path.s <= s0 + max(speed, 1.0) * cfg.horizon)
        if not reach.any():
            return np.inf
        kappa = np.maximum(np.abs(path.curvature[reach]), 1e-9)
        ahead = path.s[reach] - s0
        squared = cfg.curve_lateral_accel / kappa + 2.0 * cfg.curve_braking * ahead
        return float(np.sqrt(squared.min()))

    def _cartesian(self, path, s, s_dot, s_ddot, d, d_dot, d_ddot) -> tuple[np.ndarray, ...]:
        """Pose, heading relative to the path, speed, curvature and tangential acceleration of
        Frenet trajectories: the velocity is ``A t + B n`` in the path's moving frame (t
        tangent, n normal)."""
        xr, yr, psi, kappa = path.sample(s)
        x, y = xr - d * np.sin(psi), yr + d * np.cos(psi)
        a_t = (1.0 - kappa * d) * s_dot
        b_n = d_dot
        psi_dot = kappa * s_dot
        da_t = (1.0 - kappa * d) * s_ddot - kappa * d_dot * s_dot - b_n * psi_dot
        db_n = d_ddot + a_t * psi_dot
        v = np.hypot(a_t, b_n)
        yaw = np.arctan2(b_n, np.maximum(a_t, self.cfg.low_speed))
        heading = psi + yaw
        safe = np.maximum(v, 1e-6)
        accel = (a_t * da_t + b_n * db_n) / safe
        curvature = (a_t * db_n - b_n * da_t) / safe**3
        curvature = np.where(v > self.cfg.low_speed, curvature, kappa)  # slow: along the path
        return x, y, heading, yaw, v, curvature, accel

    def _clearance(
        self, p: _Paths, scene: _Scene, followers: bool, following: bool = True
    ) -> Asking[np.ndarray]:
        """Smallest gap ``[C, K]`` between the ego's and the road users' covering circles, the
        users where the scene's prediction puts them beside each candidate, capped at
        ``clearance_range``; without `followers`, those right behind the ego in its lane now
        are left out; without `following`, so is each user at the times it follows the ego
        (behind it, overlapping it sideways, heading within ``follower_heading`` of it)."""
        users, far = scene.users, self.cfg.clearance_range
        keep = np.ones(len(users), dtype=bool)
        if not followers:
            keep = ~self._followers(p.x[0, 0], p.y[0, 0], p.heading[0, 0], users, scene.ego_size)
        if not keep.any():
            return np.full(p.x.shape, far)
        poses = yield Request(scene.prediction, p.x, p.y, p.heading, p.v)
        ux, uy, uh = (a[:, keep] for a in poses)  # [C|1, M, K]
        length, width = users.length[keep], users.width[keep]
        n = self.cfg.circles
        ego_len, ego_width = scene.ego_size
        ego_r = np.hypot(ego_len / (2 * n), ego_width / 2)
        user_r = np.hypot(length / (2 * n), width / 2)  # [M]
        near = self._near(p, ux, uy, far + (ego_len + length) / 2 + ego_r + user_r)
        if not near.any():
            return np.full(p.x.shape, far)
        ux, uy, uh = ux[:, near], uy[:, near], uh[:, near]
        length, width, user_r = length[near], width[near], user_r[near]
        # torch: its broadcasting over these [C, K, n, M n] arrays is ~3x numpy's
        along = torch.from_numpy((np.arange(n) + 0.5) / n - 0.5)
        ego = _circles(*(torch.from_numpy(a) for a in (p.x, p.y, p.heading)), along * ego_len)
        by_time = (torch.from_numpy(a).transpose(1, 2).contiguous() for a in (ux, uy, uh))
        cx, cy = (
            c.flatten(2)[:, :, None]  # [C|1, K, 1, M n]
            for c in _circles(*by_time, torch.from_numpy(length)[:, None] * along)
        )
        apart = torch.hypot(ego[0][..., None] - cx, ego[1][..., None] - cy)
        nearest = apart.unflatten(-1, (len(length), n)).amin(dim=(2, 4))  # [C, K, M]
        if not following:
            behind = self._following(p, ux, uy, uh, width, ego_width)
            nearest = nearest.masked_fill(torch.from_numpy(behind).transpose(1, 2), torch.inf)
        gap = ((nearest - ego_r) - torch.from_numpy(user_r)).amin(dim=2)
        return np.minimum(gap.numpy(), far)

    @staticmethod
    def _near(p: _Paths, ux: np.ndarray, uy: np.ndarray, reach: np.ndarray) -> np.ndarray:
        """``[M]``: the users (centres ``[C|1, M, K]``) that come within `reach` ``[M]`` of a
        candidate's centre at some time, by the boxes bounding both over the candidates: a
        lower bound on every distance, so no user is left out that comes that close."""
        ex = p.x.min(axis=0), p.x.max(axis=0)  # [K]
        ey = p.y.min(axis=0), p.y.max(axis=0)
        gx = np.maximum(np.maximum(ux.min(axis=0) - ex[1], ex[0] - ux.max(axis=0)), 0.0)
        gy = np.maximum(np.maximum(uy.min(axis=0) - ey[1], ey[0] - uy.max(axis=0)), 0.0)
        return (np.hypot(gx, gy) < reach[:, None]).any(axis=1)

    def _following(self, p: _Paths, ux, uy, uh, width: np.ndarray, ego_width: float) -> np.ndarray:
        """``[C, M, K]``: the users (poses ``[C|1, M, K]``) behind the ego of each candidate,
        overlapping it sideways and heading its way, at each time."""
        heading = p.heading[:, None]
        aligned = np.cos(uh - heading) > np.cos(self.cfg.follower_heading)
        dx, dy = ux - p.x[:, None], uy - p.y[:, None]
        return _behind(dx, dy, heading, width[:, None], ego_width) & aligned

    @staticmethod
    def _followers(x, y, heading, users: RoadUsers, ego_size) -> np.ndarray:
        """Users behind the ego and overlapping it sideways: their distance is theirs to keep."""
        return _behind(users.x - x, users.y - y, heading, users.width, ego_size[1])
