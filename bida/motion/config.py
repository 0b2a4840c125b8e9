"""Schemas of the lower level (paper Sec. III-A.3): a Frenet lattice planner at each decision,
a kinematic-bicycle MPC (CasADi) at every simulation step; each default is set here."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum, auto
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bida.errors import ConfigError, choice, require


def _positive(values: list[float], key: str) -> None:
    require(len(values) >= 1, key, "needs at least one value")
    require(all(v > 0 for v in values), key, f"must all be > 0, got {list(values)}")


@dataclass
class LatticeConfig:
    """Frenet lattice: which end states are sampled, the limits they must keep, their cost."""

    dt: float = 0.1
    """time step of the planned trajectories [s]"""
    path_spacing: float = 0.5
    """reference paths (lane centrelines) are sampled this often [m]"""
    end_times: list[float] = field(default_factory=lambda: [1.0, 2.0, 2.5, 3.0, 4.0, 5.0])
    """sampled manoeuvre durations [s]; the horizon is the longest"""
    lateral_offsets: list[float] = field(default_factory=lambda: [-0.25, 0.0, 0.25])
    """sampled end offsets around the target lane's centre [m]"""
    speed_offsets: list[float] = field(default_factory=lambda: [-2.0, 0.0, 2.0])
    """sampled end speeds around the target speed [m/s]"""
    follow_leader: bool = True
    """sample end speeds around the nearest leader's on the path too, where it is slower than
    the target (Werling's following): a lane change or lane keeping behind a slower vehicle
    adapts to it instead of falling back to braking in the ego's lane"""
    fail_safe: bool = True
    """a candidate that meets someone only after the next replan is kept when braking from then
    on at comfort_decel meets no one but its followers, the others at constant velocity (Pek &
    Althoff's fail-safe trajectories): the ego holds the decided speed behind a slower vehicle
    while it can still brake for it, as the decision level's does, instead of slowing for what
    the next decision may avoid (the closed loop asks for it in scenes without pedestrians:
    bida.motion.closed_loop)"""
    follower_heading: float = 0.785
    """a road user behind the ego, overlapping it sideways and heading within this of it [rad]
    follows it: keeping its distance from a fail-safe braking ego is its part (as in RSS)"""
    max_speed: float = 36.0
    """reject faster plans [m/s]"""
    speed_reach: float = 0.6
    """end speeds are clipped to v0 + speed_reach * accel_limits * T"""
    accel_limits: list[float] = field(default_factory=lambda: [-6.0, 3.0])
    """reject plans outside these tangential accelerations [m/s^2]"""
    max_curvature: float = 0.12
    """reject plans curving more [1/m] (MPC steering bound: ~0.13)"""
    max_lateral_accel: float = 5.0
    """reject plans with more lateral acceleration [m/s^2]"""
    curve_lateral_accel: float = 3.0
    """the target speed is capped to take curves ahead with this [m/s^2]"""
    curve_braking: float = 2.0
    """and no higher than the ego can still brake at this to each curve's speed before the
    curve [m/s^2] (0: the sharpest curve within reach of the horizon caps the target speed from
    the moment it comes into reach)"""
    low_speed: float = 1.0
    """below this [m/s] curvature is not checked, heading follows the path"""
    standstill_speed: float = 0.1
    """below this [m/s] the ego stands: a road user it touches then ran into it (a creeping ego
    that touches someone collides)"""
    safety_margin: float = 0.5
    """reject plans closer than this to a predicted road user [m]"""
    road_edge_margin: float = 0.2
    """reject plans whose ego corners come closer than this to the carriageway's edges [m]: the
    MPC tracks within millimetres on average but centimetres at the peaks, and a plan that
    grazes the edge left the road under it"""
    stop_margin: float = 0.5
    """at target speed 0 the ego's front stops this far before a stop line [m]"""
    stop_offsets: list[float] = field(default_factory=lambda: [0.0, 1.0, 2.0])
    """sampled stopping points this much further back [m]"""
    fallback_decels: list[float] = field(default_factory=lambda: [0.0, -2.0, -4.0, -6.0])
    """when no plan passes: keep the lane and hold the speed (0) or brake to a stop [m/s^2]"""
    lane_tolerance: float = 0.5
    """fallbacks keep to the ego's own lane too where its centre is this far off the target [m]"""
    comfort_decel: float = -4.0
    """fallbacks braking harder than this are emergencies [m/s^2] (ranked after comfort ones)"""
    circles: int = 3
    """covering circles per road user for the clearance"""
    clearance_range: float = 30.0
    """the clearance is measured up to this [m]: users farther from every candidate at every
    time are left out of its computation (beyond it the proximity cost's integrand is below
    exp(-15) at the default proximity_scale)"""
    ignore_followers: bool = True
    """users right behind the ego in its lane keep their own distance"""
    replan_tolerance: float = 0.5
    """replan from the previous plan while the ego is this close to it [m]"""
    w_lateral_jerk: float = 0.05
    """cost: integral of squared lateral jerk (a lane change takes 2.5 s, the quickest the
    lateral acceleration limit leaves among end_times: the decision level's takes ~1.3 s)"""
    w_longitudinal_jerk: float = 0.03
    """cost: integral of squared longitudinal jerk (a speed step is reached in 1-2 s)"""
    w_time: float = 10.0
    """cost per second of manoeuvre"""
    w_lateral_offset: float = 200.0
    """cost per squared metre off the target lane's centre (settle on it)"""
    w_speed: float = 20.0
    """cost per squared m/s off the target speed (reach the meta-action's)"""
    w_proximity: float = 5.0
    """cost of proximity: integral of exp(-clearance / proximity_scale)"""
    w_stop_gap: float = 2.0
    """cost per squared metre a stop ends short of its stop line's margin"""
    proximity_scale: float = 2.0
    """length scale of the proximity cost [m]"""

    def __post_init__(self) -> None:
        require(self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        require(self.path_spacing > 0, "path_spacing", "must be > 0")
        _positive(self.end_times, "end_times")
        require(
            all(abs(t / self.dt - round(t / self.dt)) < 1e-9 for t in self.end_times),
            "end_times",
            f"must be multiples of dt ({self.dt})",
        )
        require(len(self.lateral_offsets) >= 1, "lateral_offsets", "needs at least one value")
        require(len(self.speed_offsets) >= 1, "speed_offsets", "needs at least one value")
        require(self.max_speed > 0, "max_speed", "must be > 0")
        require(0 < self.speed_reach <= 1, "speed_reach", "must lie in (0, 1]")
        require(len(self.accel_limits) == 2, "accel_limits", "must be [min, max]")
        require(self.accel_limits[0] < 0 < self.accel_limits[1], "accel_limits", "[neg, pos]")
        require(self.max_curvature > 0, "max_curvature", "must be > 0")
        require(self.max_lateral_accel > 0, "max_lateral_accel", "must be > 0")
        require(
            0 < self.curve_lateral_accel <= self.max_lateral_accel,
            "curve_lateral_accel",
            "must lie in (0, max_lateral_accel]",
        )
        require(
            0 <= self.curve_braking <= -self.accel_limits[0],
            "curve_braking",
            "must lie in [0, -accel_limits[0]]",
        )
        require(self.low_speed > 0, "low_speed", "must be > 0")
        require(
            0 <= self.standstill_speed <= self.low_speed,
            "standstill_speed",
            "must lie in [0, low_speed]",
        )
        require(self.safety_margin >= 0, "safety_margin", "must be >= 0")
        require(self.road_edge_margin >= 0, "road_edge_margin", "must be >= 0")
        require(self.stop_margin >= 0, "stop_margin", "must be >= 0")
        require(len(self.stop_offsets) >= 1, "stop_offsets", "needs at least one value")
        require(min(self.stop_offsets) >= 0, "stop_offsets", "must all be >= 0")
        require(len(self.fallback_decels) >= 1, "fallback_decels", "needs at least one value")
        require(
            all(self.accel_limits[0] <= a <= 0 for a in self.fallback_decels),
            "fallback_decels",
            "must lie in [accel_limits[0], 0]",
        )
        require(
            self.accel_limits[0] <= self.comfort_decel <= 0,
            "comfort_decel",
            "must lie in [accel_limits[0], 0]",
        )
        require(self.lane_tolerance >= 0, "lane_tolerance", "must be >= 0")
        require(self.circles >= 1, "circles", "must be >= 1")
        require(
            self.clearance_range > self.safety_margin, "clearance_range", "must be > safety_margin"
        )
        require(0 < self.follower_heading < 1.571, "follower_heading", "must lie in (0, pi / 2)")
        require(self.replan_tolerance >= 0, "replan_tolerance", "must be >= 0")
        require(self.proximity_scale > 0, "proximity_scale", "must be > 0")
        weights = ("lateral_jerk", "longitudinal_jerk", "time", "lateral_offset", "speed")
        for name in (*weights, "proximity", "stop_gap"):
            require(getattr(self, f"w_{name}") >= 0, f"w_{name}", "must be >= 0")

    @property
    def horizon(self) -> float:
        return max(self.end_times)


class Solver(StrEnum):
    """The CasADi ``nlpsol`` plugin the MPC solves with."""

    sqpmethod = auto()
    """SQP, its QPs by ``qpsol``"""
    ipopt = auto()
    """interior point"""


class QPSolver(StrEnum):
    """The CasADi ``conic`` plugin of the SQP's QPs."""

    hpipm = auto()
    """interior point over the horizon's stages (Riccati recursion): its cost barely grows with
    the bounds that are active, as at a standstill"""
    qrqp = auto()
    """CasADi's own active-set solver on the sparse QP"""


def _solver_options() -> dict[str, Any]:
    """``casadi.nlpsol`` options of each solver, and ``casadi.conic`` options of each QP solver
    (the SQP's): quiet, failures left to the fallback."""
    return {
        "hpipm": {
            "error_on_fail": False,
            "inf": 1e3,  # bounds beyond are none: positions are posed relative to the ego
            # residuals far below the SQP's tolerances: with HPIPM's defaults (1e-8 in
            # "speed" and "robust" alike) the SQP's steps stall short of its own tolerance
            "hpipm": {
                "mode": "speed",
                "iter_max": 100,
                **{f"res_{r}_max": 1e-10 for r in ("g", "b", "d", "m")},
            },
        },
        "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
        "sqpmethod": {
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
        },
        "ipopt": {
            "print_time": False,
            "error_on_fail": False,
            "ipopt": {"print_level": 0, "sb": "yes"},
        },
    }


@dataclass
class MPCConfig:
    """Kinematic-bicycle MPC: horizon, weights, bounds, solver, fallback."""

    horizon: int = 20
    """prediction horizon N [steps]"""
    dt: float = 0.1
    """time step [s]"""
    substeps: int = 2
    """Euler steps per MPC step (dt / substeps = the simulator's 0.05 s)"""
    w_lateral: float = 20.0
    """cost per squared metre of lateral error to the reference"""
    w_longitudinal: float = 1.0
    """cost per squared metre of longitudinal error"""
    w_heading: float = 10.0
    """cost per squared radian of heading error"""
    w_speed: float = 1.0
    """cost per squared m/s of speed error"""
    w_accel: float = 0.05
    """cost per squared m/s^2 of acceleration"""
    w_steering: float = 1.0
    """cost per squared radian of steering"""
    w_accel_rate: float = 0.5
    """cost per squared change of acceleration between steps"""
    w_steering_rate: float = 20.0
    """cost per squared change of steering between steps"""
    terminal_factor: float = 2.0
    """the last step's tracking terms count this much more"""
    accel_limits: list[float] = field(default_factory=lambda: [-6.0, 3.0])
    """acceleration bounds [m/s^2] (the scenario's ego_accel_limits)"""
    max_steering: float = 0.6
    """steering bound [rad]"""
    max_steering_rate: float = 1.0
    """steering rate bound [rad/s]"""
    max_speed: float = 40.0
    """speed bound [m/s] (highway-env's Vehicle.MAX_SPEED)"""
    solver: Solver = Solver.sqpmethod
    """sqpmethod (SQP) or ipopt"""
    qpsol: QPSolver = QPSolver.hpipm
    """the SQP's QP solver: hpipm or qrqp (the same solutions, to solver tolerance)"""
    max_iter: int = 10
    """SQP / IPOPT iterations per call"""
    solver_options: dict[str, Any] = field(default_factory=_solver_options)
    """casadi.nlpsol options of each solver and casadi.conic options of each QP solver, by its
    name"""
    fallback_decel: float = -4.0
    """on solver failure: brake with this along the current lane [m/s^2]"""
    reuse_tolerance: float | None = 1e-9
    """a warm call whose every parameter is within this of the last solved problem's (positions
    relative to the ego) reuses its solution: a standing ego before a standing reference poses
    the same problem step after step; three orders below the SQP's own tolerances (1e-6).
    None: solve every call"""

    def __post_init__(self) -> None:
        self.solver = choice(Solver, self.solver, "solver")
        self.qpsol = choice(QPSolver, self.qpsol, "qpsol")
        require(self.horizon >= 1, "horizon", f"must be >= 1, got {self.horizon}")
        require(self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        require(self.substeps >= 1, "substeps", "must be >= 1")
        for name in ("lateral", "longitudinal", "heading", "speed", "accel", "steering"):
            require(getattr(self, f"w_{name}") >= 0, f"w_{name}", "must be >= 0")
        for name in ("accel_rate", "steering_rate"):
            require(getattr(self, f"w_{name}") >= 0, f"w_{name}", "must be >= 0")
        require(self.terminal_factor >= 0, "terminal_factor", "must be >= 0")
        require(len(self.accel_limits) == 2, "accel_limits", "must be [min, max]")
        require(self.accel_limits[0] < 0 < self.accel_limits[1], "accel_limits", "[neg, pos]")
        require(0 < self.max_steering < 1.5, "max_steering", "must lie in (0, 1.5) rad")
        require(self.max_steering_rate > 0, "max_steering_rate", "must be > 0")
        require(self.max_speed > 0, "max_speed", "must be > 0")
        require(self.max_iter >= 0, "max_iter", f"must be >= 0, got {self.max_iter}")
        require(
            self.reuse_tolerance is None or self.reuse_tolerance >= 0,
            "reuse_tolerance",
            "must be >= 0 or None",
        )
        require(
            self.accel_limits[0] <= self.fallback_decel < 0,
            "fallback_decel",
            "must lie in [accel_limits[0], 0)",
        )


class PredictionKind(StrEnum):
    """What the planner expects the other road users to do (:mod:`bida.motion.prediction`)."""

    interactive = auto()
    """the envs layer's reactive prediction, beside each candidate"""
    cv = auto()
    """constant velocity (the paper's planner)"""


@dataclass
class MotionConfig:
    """The lower level: a lattice planner at the decision rate, an MPC at every simulation step."""

    lattice: LatticeConfig = field(default_factory=LatticeConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)
    prediction: PredictionKind = PredictionKind.interactive
    """interactive (the others react to each candidate) or cv"""
    forecast_dt: float = 0.25
    """the interactive prediction's step [s], interpolated to the lattice's"""

    def __post_init__(self) -> None:
        self.prediction = choice(PredictionKind, self.prediction, "prediction")
        require(self.forecast_dt > 0, "forecast_dt", f"must be > 0, got {self.forecast_dt}")


def load_motion_config(**overrides: Any) -> MotionConfig:
    """The default :class:`MotionConfig` with `overrides` (nested mappings, e.g.
    ``mpc={"max_iter": 0}``), validated; errors name the key."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(MotionConfig), overrides)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        raise ConfigError(str(error.full_key or "?"), str(error.msg).splitlines()[0]) from None
