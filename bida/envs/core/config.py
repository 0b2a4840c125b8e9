"""The scenario schemas (paper Table I): one typed, validated config per scenario, shared by
the highway-env scenarios and the batched worlds."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bida.envs.core.reward import RewardConfig
from bida.envs.core.units import KMH
from bida.errors import ConfigError, require


@dataclass
class ScenarioConfig:
    """Keys common to both scenarios (see ``conf/env/*.yaml`` for what each one means)."""

    vehicles_count: int = 20
    lanes: int = 5
    lane_width: float = 3.5
    speed_limit_kmh: float = 120.0
    sv_speed_kmh: list[float] = field(default_factory=lambda: [80.0, 120.0])
    sv_model: str = "idm_mobil"
    simulation_frequency: int = 20
    policy_frequency: int = 2
    duration: float = 20.0
    ego_speed_kmh: float = 100.0
    ego_target_speeds_kmh: list[float] = field(
        default_factory=lambda: [60.0, 75.0, 90.0, 105.0, 120.0]
    )
    ego_accel_limits: list[float] = field(default_factory=lambda: [-6.0, 3.0])
    sensing_range: float = 100.0
    observed_objects: int = 10
    interaction_radius: float = 60.0
    invasive_decel: float = -2.0
    spawn_gap: float = 15.0
    reward: RewardConfig = field(default_factory=RewardConfig)

    SV_MODELS: ClassVar[tuple[str, ...]] = ("idm_mobil", "idm")

    def __post_init__(self) -> None:
        require(
            self.vehicles_count >= 0, "vehicles_count", f"must be >= 0, got {self.vehicles_count}"
        )
        require(self.lanes >= 1, "lanes", f"must be >= 1, got {self.lanes}")
        require(self.lane_width > 0, "lane_width", f"must be > 0, got {self.lane_width}")
        require(self.speed_limit_kmh > 0, "speed_limit_kmh", "must be > 0")
        low, high = require_pair(self.sv_speed_kmh, "sv_speed_kmh")
        require(
            0 <= low <= high <= self.speed_limit_kmh,
            "sv_speed_kmh",
            f"must satisfy 0 <= low <= high <= speed_limit_kmh, got {list(self.sv_speed_kmh)}",
        )
        require(
            self.sv_model in self.SV_MODELS,
            "sv_model",
            f"must be one of {', '.join(self.SV_MODELS)}, got {self.sv_model!r}",
        )
        require(self.simulation_frequency > 0, "simulation_frequency", "must be > 0")
        require(
            self.policy_frequency > 0 and self.simulation_frequency % self.policy_frequency == 0,
            "policy_frequency",
            f"must divide simulation_frequency ({self.simulation_frequency}), "
            f"got {self.policy_frequency}",
        )
        require(self.duration > 0, "duration", "must be > 0")
        require(len(self.ego_target_speeds_kmh) >= 2, "ego_target_speeds_kmh", "needs >= 2 speeds")
        require(
            list(self.ego_target_speeds_kmh) == sorted(self.ego_target_speeds_kmh),
            "ego_target_speeds_kmh",
            "must be increasing",
        )
        a_min, a_max = require_pair(self.ego_accel_limits, "ego_accel_limits")
        require(a_min < 0 < a_max, "ego_accel_limits", "must be [negative, positive]")
        require(self.sensing_range > 0, "sensing_range", "must be > 0")
        require(self.observed_objects >= 1, "observed_objects", "must be >= 1")
        require(self.invasive_decel < 0, "invasive_decel", "must be < 0")

    @property
    def speed_limit(self) -> float:
        return self.speed_limit_kmh * KMH


def require_pair(values: list[float], key: str) -> tuple[float, float]:
    require(len(values) == 2, key, f"must have two values, got {list(values)}")
    return float(values[0]), float(values[1])


def build_config(cls: type[ScenarioConfig], mapping: dict[str, Any]) -> ScenarioConfig:
    """Typed, validated scenario config from a plain mapping; errors name the key."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(cls), mapping)
        return OmegaConf.to_object(merged)
    except OmegaConfBaseException as error:
        key = error.full_key or "?"
        raise ConfigError(str(key), str(error.msg).splitlines()[0]) from None


@dataclass
class HighwayConfig(ScenarioConfig):
    """Highway keys; Table I values by default (``conf/env/highway.yaml`` documents each)."""

    road_length: float = 2000.0
    ego_start: float = 300.0
    spawn_window: list[float] = field(default_factory=lambda: [-80.0, 200.0])
    target_lane_distance: list[int] = field(default_factory=lambda: [1, 2])
    settle_lateral: float = 0.3
    settle_heading: float = 0.05
    spawn_headway: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        behind, ahead = require_pair(self.spawn_window, "spawn_window")
        require(behind < 0 < ahead, "spawn_window", "must be [negative, positive] metres")
        near, far = require_pair(self.target_lane_distance, "target_lane_distance")
        require(
            1 <= near <= far <= self.lanes - 1,
            "target_lane_distance",
            f"must satisfy 1 <= near <= far <= lanes - 1 ({self.lanes - 1})",
        )
        require(self.ego_start + behind >= 0, "ego_start", "spawn window starts before the road")


@dataclass
class RouteWeights:
    """Relative frequency of each surrounding-vehicle route (see ``TJunction.routes``)."""

    eastbound: float = 0.35
    westbound: float = 0.35
    east_right_into_side: float = 0.1
    west_left_into_side: float = 0.1
    side_right_out: float = 0.1


@dataclass
class IntersectionConfig(ScenarioConfig):
    """T-intersection keys; Table I values by default (``conf/env/intersection.yaml``)."""

    vehicles_count: int = 8
    lanes: int = 2
    speed_limit_kmh: float = 60.0
    sv_speed_kmh: list[float] = field(default_factory=lambda: [30.0, 60.0])
    sv_model: str = "idm"
    duration: float = 30.0
    ego_speed_kmh: float = 20.0
    ego_target_speeds_kmh: list[float] = field(
        default_factory=lambda: [0.0, 15.0, 30.0, 45.0, 60.0]
    )
    sensing_range: float = 60.0
    corner_radius: float = 6.0
    arm_length: float = 200.0
    side_length: float = 60.0
    ego_start_distance: float = 25.0
    exit_distance: float = 20.0
    spawn_range: list[float] = field(default_factory=lambda: [5.0, 120.0])
    routes: RouteWeights = field(default_factory=RouteWeights)
    pedestrians_per_crosswalk: int = 1
    pedestrian_speed: list[float] = field(default_factory=lambda: [1.0, 1.5])
    pedestrian_wait: list[float] = field(default_factory=lambda: [8.0, 25.0])
    crosswalk_width: float = 3.0
    kerb_width: float = 2.0
    pedestrian_approach_margin: float = 1.5

    SV_MODELS = ("idm",)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.lanes == 2, "lanes", f"the T has one lane each way (2), got {self.lanes}")
        near, far = require_pair(self.spawn_range, "spawn_range")
        require(0 <= near < far <= self.arm_length, "spawn_range", "must lie within arm_length")
        slow, fast = require_pair(self.pedestrian_speed, "pedestrian_speed")
        require(0 < slow <= fast, "pedestrian_speed", "must be positive and ordered")
        require_pair(self.pedestrian_wait, "pedestrian_wait")
        require(self.pedestrians_per_crosswalk >= 0, "pedestrians_per_crosswalk", "must be >= 0")
        require(
            0 < self.ego_start_distance < self.side_length,
            "ego_start_distance",
            "must lie on the side road",
        )
        weights = [getattr(self.routes, k) for k in RouteWeights.__dataclass_fields__]
        require(min(weights) >= 0 and sum(weights) > 0, "routes", "weights must be >= 0, not all 0")
