"""Schemas of the lower level (``conf/motion/default.yaml``): lattice planner, MPC, closed loop."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bida.errors import ConfigError, require
from bida.paths import CONF_DIR


def _positive(values: list[float], key: str) -> None:
    require(len(values) >= 1, key, "needs at least one value")
    require(all(v > 0 for v in values), key, f"must all be > 0, got {list(values)}")


@dataclass
class LatticeConfig:
    """Frenet lattice: which end states are sampled, the limits they must keep, their cost."""

    dt: float = 0.1
    path_spacing: float = 0.5
    end_times: list[float] = field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0, 5.0])
    lateral_offsets: list[float] = field(default_factory=lambda: [-0.25, 0.0, 0.25])
    speed_offsets: list[float] = field(default_factory=lambda: [-2.0, 0.0, 2.0])
    max_speed: float = 36.0
    speed_reach: float = 0.6
    accel_limits: list[float] = field(default_factory=lambda: [-6.0, 3.0])
    max_curvature: float = 0.12
    max_lateral_accel: float = 5.0
    curve_lateral_accel: float = 3.0
    low_speed: float = 1.0
    safety_margin: float = 0.5
    stop_margin: float = 0.5
    stop_offsets: list[float] = field(default_factory=lambda: [0.0, 1.0, 2.0])
    braking_decels: list[float] = field(default_factory=lambda: [-2.0, -4.0, -6.0])
    circles: int = 3
    ignore_followers: bool = True
    replan_tolerance: float = 0.5
    w_lateral_jerk: float = 1.0
    w_longitudinal_jerk: float = 0.03
    w_time: float = 10.0
    w_lateral_offset: float = 200.0
    w_speed: float = 20.0
    w_proximity: float = 5.0
    w_stop_gap: float = 2.0
    proximity_scale: float = 2.0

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
        require(self.low_speed > 0, "low_speed", "must be > 0")
        require(self.safety_margin >= 0, "safety_margin", "must be >= 0")
        require(self.stop_margin >= 0, "stop_margin", "must be >= 0")
        require(len(self.stop_offsets) >= 1, "stop_offsets", "needs at least one value")
        require(min(self.stop_offsets) >= 0, "stop_offsets", "must all be >= 0")
        require(len(self.braking_decels) >= 1, "braking_decels", "needs at least one value")
        require(
            all(self.accel_limits[0] <= a < 0 for a in self.braking_decels),
            "braking_decels",
            "must lie in [accel_limits[0], 0)",
        )
        require(self.circles >= 1, "circles", "must be >= 1")
        require(self.replan_tolerance >= 0, "replan_tolerance", "must be >= 0")
        require(self.proximity_scale > 0, "proximity_scale", "must be > 0")
        weights = ("lateral_jerk", "longitudinal_jerk", "time", "lateral_offset", "speed")
        for name in (*weights, "proximity", "stop_gap"):
            require(getattr(self, f"w_{name}") >= 0, f"w_{name}", "must be >= 0")

    @property
    def horizon(self) -> float:
        return max(self.end_times)


@dataclass
class MPCConfig:
    """Kinematic-bicycle MPC: horizon, weights, bounds, solver, fallback."""

    horizon: int = 20
    dt: float = 0.1
    substeps: int = 2
    w_lateral: float = 20.0
    w_longitudinal: float = 1.0
    w_heading: float = 10.0
    w_speed: float = 1.0
    w_accel: float = 0.05
    w_steering: float = 1.0
    w_accel_rate: float = 0.5
    w_steering_rate: float = 20.0
    terminal_factor: float = 2.0
    accel_limits: list[float] = field(default_factory=lambda: [-6.0, 3.0])
    max_steering: float = 0.6
    max_steering_rate: float = 1.0
    max_speed: float = 40.0
    solver: str = "sqpmethod"
    max_iter: int = 10
    solver_options: dict[str, Any] = field(default_factory=dict)
    fallback_decel: float = -4.0

    SOLVERS: ClassVar[tuple[str, ...]] = ("sqpmethod", "ipopt")

    def __post_init__(self) -> None:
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
        require(
            self.solver in self.SOLVERS,
            "solver",
            f"must be one of {', '.join(self.SOLVERS)}, got {self.solver!r}",
        )
        require(self.max_iter >= 0, "max_iter", f"must be >= 0, got {self.max_iter}")
        require(
            self.accel_limits[0] <= self.fallback_decel < 0,
            "fallback_decel",
            "must lie in [accel_limits[0], 0)",
        )


@dataclass
class MotionConfig:
    """The lower level: a lattice planner at the decision rate, an MPC at every simulation step."""

    lattice: LatticeConfig = field(default_factory=LatticeConfig)
    mpc: MPCConfig = field(default_factory=MPCConfig)


def load_motion_config(path: Path | None = None, **overrides: Any) -> MotionConfig:
    """``conf/motion/default.yaml`` (or `path`) as a validated :class:`MotionConfig`;
    `overrides` are nested mappings, e.g. ``mpc={"max_iter": 0}``. Errors name the key."""
    source = OmegaConf.load(path or CONF_DIR / "motion" / "default.yaml")
    try:
        merged = OmegaConf.merge(OmegaConf.structured(MotionConfig), source, overrides)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        raise ConfigError(str(error.full_key or "?"), str(error.msg).splitlines()[0]) from None
