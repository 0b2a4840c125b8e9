"""Tracking MPC on highway-env's kinematic bicycle, built once as a CasADi ``nlpsol``.

The plant is :meth:`highway_env.vehicle.kinematics.Vehicle.step`: slip angle ``beta =
atan(tan(delta) / 2)``, ``x' = v cos(psi + beta)``, ``y' = v sin(psi + beta)``, ``psi' = v
sin(beta) / (LENGTH / 2)``, ``v' = a``, integrated with forward Euler in ``substeps`` steps per MPC
interval (the simulator's own step when ``dt / substeps`` is its period). The vehicle length is
read from highway-env. Multiple shooting, bounds on acceleration, steering, speed and steering
rate, posed in stages (each stage's state carries the controls applied before it) so that the SQP's
QPs go to HPIPM's Riccati-based interior point; each call is warm-started from the previous
solution moved forward by the control period (primal only: warm multipliers made the SQP stall when
the first steering-rate bound changes). A failed or ill-posed solve never raises: the result
carries a fallback (brake, hold the given lane-keeping steering) and says why.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from bida.motion.config import MPCConfig

STATE = ("x", "y", "heading", "speed")
STALLS = ("Search_Direction_Becomes_Too_Small",)
"""SQP endings that are no failure when the iterate is feasible: the step it found was too
small to change it (at a standstill with a standing reference, the warm start is the optimum)"""
FEASIBILITY_TOLERANCE = 1e-6
"""largest bound violation [model units] of an accepted stalled iterate"""
REUSED = "Unchanged_Problem"
"""the status of a result reused from the last solve"""
CONTROL = ("acceleration", "steering")
AUGMENTED = len(STATE) + len(CONTROL)
"""a stage's state in the problem: the bicycle's and the controls applied before it"""
STAGE = AUGMENTED + len(CONTROL)
"""variables per stage but the last: its state and its controls"""


def bicycle_step(state, control, dt: float, length: float = Vehicle.LENGTH):
    """One forward-Euler step of highway-env's kinematic bicycle, for CasADi or numpy values."""
    lib = ca if isinstance(state, ca.MX | ca.SX | ca.DM) else np
    x, y, psi, v = state[0], state[1], state[2], state[3]
    a, delta = control[0], control[1]
    beta = lib.arctan(0.5 * lib.tan(delta))
    nxt = [
        x + v * lib.cos(psi + beta) * dt,
        y + v * lib.sin(psi + beta) * dt,
        psi + v * lib.sin(beta) / (length / 2) * dt,
        v + a * dt,
    ]
    return ca.vertcat(*nxt) if lib is ca else np.array(nxt)


@dataclass(frozen=True)
class MPCResult:
    """The control to apply now, the predicted horizon and how the solve went."""

    acceleration: float
    steering: float
    predicted: np.ndarray  # [N + 1, 4] states (x, y, heading, speed)
    controls: np.ndarray  # [N, 2] (acceleration, steering)
    status: str
    success: bool
    fallback: bool
    iterations: int
    solve_time: float  # [s]


class MPC:
    """Reference-tracking MPC; one CasADi solver built at construction, reused every call."""

    def __init__(self, cfg: MPCConfig, length: float = Vehicle.LENGTH) -> None:
        self.cfg = cfg
        self.length = length
        self.solver, self._lbx, self._ubx, self._lbg, self._ubg = self._build()
        self._guess: tuple[np.ndarray, np.ndarray] | None = None
        self._solved: tuple[np.ndarray, np.ndarray] | None = None
        """the last problem solved (its parameters and first rate bound) and its variables"""

    # --- construction --------------------------------------------------------------------
    def _build(self):
        """The problem in stages, as structure-exploiting QP solvers take it: variables
        ``[s_0, u_0, s_1, u_1, ..., s_N]``, each stage's state ``s_k`` the bicycle's four
        (relative to the ego's position now) and the controls applied before it (so that the
        rate terms and bounds stay within a stage); constraints ``[gap_0, con_0, gap_1, ...]``."""
        cfg, n = self.cfg, self.cfg.horizon
        s = [ca.SX.sym(f"s{k}", AUGMENTED) for k in range(n + 1)]
        u = [ca.SX.sym(f"u{k}", len(CONTROL)) for k in range(n)]
        x0 = ca.SX.sym("x0", 4)
        ref = ca.SX.sym("ref", 4, n + 1)
        u_prev = ca.SX.sym("u_prev", 2)
        h = cfg.dt / cfg.substeps
        inf, rate = np.inf, cfg.max_steering_rate * cfg.dt
        state_low = [-inf, -inf, -inf, 0.0, -inf, -inf]
        state_high = [inf, inf, inf, cfg.max_speed, inf, inf]
        w, g, lbx, ubx, lbg, ubg = [], [], [], [], [], []
        cost = 0
        for k in range(n + 1):
            w.append(s[k])
            lbx += state_low
            ubx += state_high
            if k:
                cost += self._tracking(s[k], ref[:, k], cfg.terminal_factor if k == n else 1.0)
            if k == n:
                break
            w.append(u[k])
            lbx += [cfg.accel_limits[0], -cfg.max_steering]
            ubx += [cfg.accel_limits[1], cfg.max_steering]
            du = u[k] - s[k][len(STATE) :]
            cost += cfg.w_accel * u[k][0] ** 2 + cfg.w_steering * u[k][1] ** 2
            cost += cfg.w_accel_rate * du[0] ** 2 + cfg.w_steering_rate * du[1] ** 2
            moved = s[k][: len(STATE)]
            for _ in range(cfg.substeps):
                moved = bicycle_step(moved, u[k], h, self.length)
            g.append(ca.vertcat(moved, u[k]) - s[k + 1])
            lbg += [0.0] * AUGMENTED
            ubg += [0.0] * AUGMENTED
            if k == 0:
                g.append(s[0] - ca.vertcat(x0, u_prev))
                lbg += [0.0] * AUGMENTED
                ubg += [0.0] * AUGMENTED
            g.append(du[1])
            lbg.append(-rate)
            ubg.append(rate)
        p = ca.vertcat(x0, ca.vec(ref), u_prev)
        problem = {"x": ca.vertcat(*w), "p": p, "f": cost, "g": ca.vertcat(*g)}
        solver = ca.nlpsol("mpc", cfg.solver, problem, self._solver_options())
        return solver, *(np.array(b, dtype=float) for b in (lbx, ubx, lbg, ubg))

    def _tracking(self, state, ref, weight: float):
        """One step's tracking cost: along- and across-path position, heading and speed."""
        cfg = self.cfg
        ex, ey = state[0] - ref[0], state[1] - ref[1]
        c, s = ca.cos(ref[2]), ca.sin(ref[2])
        return weight * (
            cfg.w_longitudinal * (c * ex + s * ey) ** 2
            + cfg.w_lateral * (-s * ex + c * ey) ** 2
            + cfg.w_heading * (state[2] - ref[2]) ** 2
            + cfg.w_speed * (state[3] - ref[3]) ** 2
        )

    def _solver_options(self) -> dict:
        cfg, n = self.cfg, self.cfg.horizon
        options = dict(cfg.solver_options.get(cfg.solver, {}))
        if cfg.solver == "ipopt":
            options["ipopt"] = {**options.get("ipopt", {}), "max_iter": cfg.max_iter}
            return options
        options["max_iter"] = cfg.max_iter
        options["qpsol"] = str(cfg.qpsol)
        qp = dict(cfg.solver_options.get(cfg.qpsol, {}))
        if cfg.qpsol == "hpipm":
            stages = {
                "N": n,
                "nx": [AUGMENTED] * (n + 1),
                "nu": [len(CONTROL)] * n + [0],
                "ng": [AUGMENTED + 1] + [1] * (n - 1) + [0],
            }
            qp = {**qp, **stages}
        options["qpsol_options"] = qp
        return options

    # --- solving -------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the warm start (a new episode, or a jump in the reference)."""
        self._guess = None
        self._solved = None

    def solve(
        self,
        state: np.ndarray,
        reference: np.ndarray,
        previous: tuple[float, float] = (0.0, 0.0),
        *,
        period: float | None = None,
        hold_steering: float = 0.0,
        warm: bool = True,
    ) -> MPCResult:
        """Controls that track `reference` ``[N + 1, 4]`` (x, y, heading, speed at the MPC's
        steps from now) from `state` (x, y, heading, speed), given the `previous` applied
        controls. The first control is applied for `period` seconds (``dt`` by default): its
        steering-rate bound and the warm-start shift use it. `hold_steering` is the fallback's
        steering (e.g. highway-env's lane keeping); `warm=False` solves from a cold guess.
        A warm call posing the last solved problem again (within ``reuse_tolerance``, positions
        relative to the ego) reuses its solution."""
        cfg, n = self.cfg, self.cfg.horizon
        period = cfg.dt if period is None else period
        state = np.asarray(state, dtype=float)
        reference = np.array(reference, dtype=float)
        start = time.perf_counter()
        if state.shape != (4,) or reference.shape != (n + 1, 4):
            return self.fallback(state, previous, hold_steering, period, "bad shape", start)
        if not (np.isfinite(state).all() and np.isfinite(reference).all()):
            return self.fallback(state, previous, hold_steering, period, "non-finite input", start)
        problem = self._problem(state, reference, previous, period)
        if warm and self._reusable(problem):
            return self._result(self._solved[1], state, REUSED, 0, start)
        args = self._arguments(problem, state, reference, period, warm)
        try:
            solution = self.solver(**args)
            stats = self.solver.stats()
        except RuntimeError as error:
            self.reset()
            return self.fallback(state, previous, hold_steering, period, str(error), start)
        w = np.asarray(solution["x"]).ravel()
        status = str(stats.get("return_status", "success"))
        stalled = status in STALLS and self._feasible(w, np.asarray(solution["g"]).ravel(), args)
        if not (stats["success"] or stalled) or not np.isfinite(w).all():
            self.reset()
            return self.fallback(state, previous, hold_steering, period, status, start)
        self._solved = (problem, w)
        return self._result(w, state, status, int(stats.get("iter_count", -1)), start)

    def _result(
        self, w: np.ndarray, state: np.ndarray, status: str, iterations: int, start: float
    ) -> MPCResult:
        """The solution `w` of a problem posed relative to `state` as a result; it becomes
        the next call's warm start."""
        predicted, controls = unpack(w, self.cfg.horizon)
        predicted[:, :2] += state[:2]
        self._guess = (predicted, controls)
        return MPCResult(
            acceleration=float(controls[0, 0]),
            steering=float(controls[0, 1]),
            predicted=predicted,
            controls=controls,
            status=status,
            success=True,
            fallback=False,
            iterations=iterations,
            solve_time=time.perf_counter() - start,
        )

    def arguments(
        self,
        state: np.ndarray,
        reference: np.ndarray,
        previous: tuple[float, float],
        period: float,
        warm: bool = True,
    ) -> dict[str, np.ndarray]:
        """The solver's arguments for one call of :meth:`solve` (valid `state` ``[4]`` and
        `reference` ``[N + 1, 4]``; its headings unwrapped here, in place)."""
        problem = self._problem(state, reference, previous, period)
        return self._arguments(problem, state, reference, period, warm)

    def _problem(self, state, reference, previous, period: float) -> np.ndarray:
        """What poses a call's problem: the solver's parameters and the first stage's rate
        bound. Positions are relative to the ego's now (:meth:`solve` adds it back): the same
        problem, and bounds that a structure-exploiting solver may cap stay far from every
        state. Unwraps `reference`'s headings in place."""
        reference[:, 2] = state[2] + np.unwrap(_wrap(reference[:, 2] - state[2]))
        origin = np.array([*state[:2], 0.0, 0.0])
        return np.concatenate(
            [
                state - origin,
                (reference - origin).ravel(),
                np.asarray(previous, dtype=float),
                [self.cfg.max_steering_rate * period],
            ]
        )

    def _reusable(self, problem: np.ndarray) -> bool:
        """Whether `problem` is the last one solved, within ``reuse_tolerance``."""
        tolerance = self.cfg.reuse_tolerance
        if tolerance is None or self._solved is None:
            return False
        return bool(np.abs(problem - self._solved[0]).max() <= tolerance)

    def _arguments(self, problem, state, reference, period, warm) -> dict[str, np.ndarray]:
        x_guess, u_guess = self._initial_guess(state, reference, period, warm)
        origin = np.array([*state[:2], 0.0, 0.0])
        parameters, first_rate = problem[:-1], problem[-1]
        args = {
            "x0": pack(x_guess - origin, u_guess, parameters[-len(CONTROL) :]),
            "p": parameters,
            "lbx": self._lbx,
            "ubx": self._ubx,
            "lbg": self._lbg.copy(),
            "ubg": self._ubg.copy(),
        }
        args["lbg"][2 * AUGMENTED] = -first_rate  # the first stage's rate bound, after its
        args["ubg"][2 * AUGMENTED] = first_rate  # gap and its initial state
        return args

    @staticmethod
    def _feasible(w: np.ndarray, g: np.ndarray, args: dict) -> bool:
        """Whether the iterate `w` (constraints `g`) keeps every bound of the problem `args`."""
        violation = max(
            np.max(args["lbx"] - w, initial=0.0),
            np.max(w - args["ubx"], initial=0.0),
            np.max(args["lbg"] - g, initial=0.0),
            np.max(g - args["ubg"], initial=0.0),
        )
        return bool(violation <= FEASIBILITY_TOLERANCE)

    def _initial_guess(self, state, reference, period, warm) -> tuple[np.ndarray, np.ndarray]:
        """The previous solution moved forward by `period`, or the reference itself (cold)."""
        n = self.cfg.horizon
        if warm and self._guess is not None:
            steps = np.arange(n + 1) + period / self.cfg.dt
            predicted, controls = self._guess
            x = np.stack(
                [np.interp(steps, np.arange(n + 1), predicted[:, i]) for i in range(4)], axis=1
            )
            u = np.stack(
                [np.interp(steps[:-1], np.arange(n), controls[:, i]) for i in range(2)], axis=1
            )
            x[0] = state
            return x, u
        x = reference.copy()
        x[0] = state
        return x, np.zeros((n, 2))

    def fallback(
        self,
        state: np.ndarray,
        previous: tuple[float, float],
        hold_steering: float,
        period: float,
        status: str,
        start: float | None = None,
    ) -> MPCResult:
        """Brake (without reversing) and steer towards `hold_steering` within the rate bound;
        `status` says why. `start` is when the call began (for its reported time)."""
        start = time.perf_counter() if start is None else start
        state = np.asarray(state, dtype=float)
        cfg, n = self.cfg, self.cfg.horizon
        speed = float(state[3]) if state.shape == (4,) and np.isfinite(state[3]) else 0.0
        accel = max(cfg.fallback_decel, -max(speed, 0.0) / period)
        rate = cfg.max_steering_rate * period
        steering = float(
            np.clip(
                np.clip(hold_steering, previous[1] - rate, previous[1] + rate),
                -cfg.max_steering,
                cfg.max_steering,
            )
        )
        return MPCResult(
            acceleration=accel,
            steering=steering,
            predicted=np.full((n + 1, 4), np.nan),
            controls=np.tile([accel, steering], (n, 1)),
            status=status,
            success=False,
            fallback=True,
            iterations=0,
            solve_time=time.perf_counter() - start,
        )


def pack(states: np.ndarray, controls: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """The problem's variables from `states` ``[N + 1, 4]``, `controls` ``[N, 2]`` and the
    `previous` controls ``[2]`` (applied before the first)."""
    before = np.vstack([previous, controls])
    stages = np.hstack([states, before])
    return np.concatenate([np.hstack([stages[:-1], controls]).ravel(), stages[-1]])


def unpack(w: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """States ``[N + 1, 4]`` and controls ``[N, 2]`` of the problem's variables `w`."""
    stages = w[: n * STAGE].reshape(n, STAGE)
    states = np.vstack([stages[:, : len(STATE)], w[n * STAGE : n * STAGE + len(STATE)]])
    return states, stages[:, AUGMENTED:].copy()


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi
