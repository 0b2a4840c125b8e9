"""The scenario schemas (paper Table I): one typed, validated config per scenario, shared by
the highway-env scenarios and the batched worlds; each default is set and documented here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum, auto
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from bida.envs.core.reward import RewardConfig
from bida.envs.core.units import KMH
from bida.errors import ConfigError, choice, require


class SVModel(StrEnum):
    """How the surrounding vehicles (SVs) drive."""

    idm_mobil = auto()
    """IDM along the lane, MOBIL lane changes"""
    idm = auto()
    """IDM only, no lane changes"""


MAX_VEHICLES = 200
"""the most surrounding vehicles a scene is drawn with (highway-env's spawn loop does not end
when a road has no room left)"""


@dataclass
class ScenarioConfig:
    """Keys common to both scenarios (paper Table I); the defaults are the highway's."""

    vehicles_count: int = 20
    """surrounding vehicles: 10 / 20 / 30"""
    lanes: int = 5
    """number of lanes"""
    lane_width: float = 3.5
    """lane width [m]"""
    speed_limit_kmh: float = 120.0
    """road speed limit"""
    sv_speed_kmh: list[float] = field(default_factory=lambda: [80.0, 120.0])
    """SV desired speeds, uniform"""
    sv_model: SVModel = SVModel.idm_mobil
    """SV behaviour: IDM + MOBIL lane changes (idm: no lane changes)"""
    simulation_frequency: int = 20
    """simulation steps per second [Hz]"""
    policy_frequency: int = 2
    """decisions per second"""
    duration: float = 20.0
    """episode time limit [s]"""
    ego_speed_kmh: float = 100.0
    """the ego's initial speed"""
    ego_target_speeds_kmh: list[float] = field(
        default_factory=lambda: [60.0, 75.0, 90.0, 105.0, 120.0]
    )
    """the ego's FASTER / SLOWER steps"""
    ego_accel_limits: list[float] = field(default_factory=lambda: [-6.0, 3.0])
    """the ego's acceleration bounds [m/s^2]"""
    sensing_range: float = 100.0
    """the ego observes road users up to this far [m]"""
    observed_objects: int = 10
    """K nearest road users in the observation"""
    interaction_radius: float = 60.0
    """SVs farther than this cannot be braking because of the ego [m]"""
    invasive_decel: float = -2.0
    """an invasive action: an SV braking below this because of the ego [m/s^2]"""
    invasive_release: float = -1.0
    """a forced SV is released once its braking eases above this (hysteresis) [m/s^2]"""
    invasive_min_speed: float = 1.0
    """a vehicle slower than this is not forced to brake (IDM brakes hard at a standstill, and
    the speed is floored at 0) [m/s]"""
    manoeuvre_window: float = 4.0
    """an ego manoeuvre (a lane change, the turn, the exit) is recent this long after it starts:
    followers braking then count as invasive actions, on the highway as cut-ins [s]"""
    spawn_gap: float = 15.0
    """at reset, two vehicles in a lane are at least this far apart [m] (see spawn_headway)"""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """the reward's weights and constants"""

    def __post_init__(self) -> None:
        self.sv_model = choice(SVModel, self.sv_model, "sv_model")
        require(
            0 <= self.vehicles_count <= MAX_VEHICLES,
            "vehicles_count",
            f"must be in [0, {MAX_VEHICLES}] (the scene is drawn on a finite road), "
            f"got {self.vehicles_count}",
        )
        require(self.lanes >= 1, "lanes", f"must be >= 1, got {self.lanes}")
        require(
            self.invasive_decel < self.invasive_release <= 0.0,
            "invasive_release",
            f"must be in (invasive_decel, 0], got {self.invasive_release}",
        )
        require(self.manoeuvre_window >= 0.0, "manoeuvre_window", "must be >= 0")
        require(self.lane_width > 0, "lane_width", f"must be > 0, got {self.lane_width}")
        require(self.speed_limit_kmh > 0, "speed_limit_kmh", "must be > 0")
        low, high = require_pair(self.sv_speed_kmh, "sv_speed_kmh")
        require(
            0 <= low <= high <= self.speed_limit_kmh,
            "sv_speed_kmh",
            f"must satisfy 0 <= low <= high <= speed_limit_kmh, got {list(self.sv_speed_kmh)}",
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
        require(self.interaction_radius >= 0, "interaction_radius", "must be >= 0")
        require(self.spawn_gap > 0, "spawn_gap", f"must be > 0, got {self.spawn_gap}")
        require(
            0 <= self.ego_speed_kmh <= self.speed_limit_kmh,
            "ego_speed_kmh",
            f"must be in [0, speed_limit_kmh], got {self.ego_speed_kmh}",
        )

    @property
    def speed_limit(self) -> float:
        return self.speed_limit_kmh * KMH

    @property
    def task_feature_bound(self) -> float:
        """The largest magnitude the two task features of the observation's ego row reach (each
        scenario defines its own features)."""
        raise NotImplementedError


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
    """Multi-lane highway (paper Table I); ``gym.make("bida/highway-v0", config={...})`` takes
    these keys."""

    road_length: float = 2000.0
    """road length [m]"""
    ego_start: float = 300.0
    """ego's initial position along the road [m]"""
    spawn_window: list[float] = field(default_factory=lambda: [-80.0, 200.0])
    """SVs are placed this far behind / ahead of the ego [m]"""
    target_lane_distance: list[int] = field(default_factory=lambda: [1, 2])
    """the target lane is this many lanes away (drawn uniformly)"""
    settle_lateral: float = 0.3
    """settled: within this of the target lane's centre [m] (and settle_heading)"""
    settle_heading: float = 0.05
    """settled: within this of the target lane's heading [rad] (and settle_lateral)"""
    spawn_headway: float = 1.0
    """at reset, lane neighbours are spawn_gap + this * speed apart [s]; the window may grow"""
    ego_safe_lane_changes: bool = False
    """the ego's lane changes are carried out only where MOBIL's safety criterion admits them
    (its new follower, by its own IDM, would brake no harder than highway-env's 2 m/s^2 behind
    it: the test highway-env's vehicles make of their own changes); else the ego keeps its
    lane. Off: highway-env's MDP. On: the MDP ``search.safe_lane_changes`` plans in (whose
    model, not seeing the follower's desired speed, takes it as its speed), to train its
    networks"""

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

    @property
    def task_feature_bound(self) -> float:
        """1: the task features are lateral offsets within the carriageway over (half) its
        width; the ego's centre leaves it only at the step that ends the episode."""
        return 1.0


@dataclass
class RouteWeights:
    """Relative frequency of each surrounding-vehicle route (see ``TJunction.routes``)."""

    eastbound: float = 0.35
    """straight along the main road, eastwards"""
    westbound: float = 0.35
    """straight along the main road, westwards"""
    east_right_into_side: float = 0.1
    """eastbound, turning right into the side road"""
    west_left_into_side: float = 0.1
    """westbound, turning left into the side road"""
    side_right_out: float = 0.1
    """out of the side road, turning right (then eastbound)"""


@dataclass
class IntersectionConfig(ScenarioConfig):
    """Unsignalized T-intersection (paper Table I): the ego turns left from the side road onto
    the main road, across oncoming traffic and past crossing pedestrians;
    ``gym.make("bida/t-intersection-v0", config={...})`` takes these keys."""

    vehicles_count: int = 8
    """surrounding vehicles: 6 / 8 / 10"""
    lanes: int = 2
    """one lane each way on the main road (and on the side road)"""
    speed_limit_kmh: float = 60.0
    """road speed limit"""
    sv_speed_kmh: list[float] = field(default_factory=lambda: [30.0, 60.0])
    """SV desired speeds, uniform"""
    sv_model: SVModel = SVModel.idm
    """SV behaviour: IDM, yielding by lane priority and to pedestrians"""
    duration: float = 30.0
    """episode time limit [s]"""
    ego_speed_kmh: float = 20.0
    """the ego's initial speed"""
    ego_target_speeds_kmh: list[float] = field(
        default_factory=lambda: [0.0, 15.0, 30.0, 45.0, 60.0]
    )
    """the ego's FASTER / SLOWER steps"""
    sensing_range: float = 60.0
    """the ego observes road users up to this far [m]"""
    corner_radius: float = 6.0
    """kerb radius; the junction mouths are lane_width + this from its centre [m]"""
    arm_length: float = 200.0
    """length of each main-road arm [m]"""
    side_length: float = 60.0
    """length of the side road [m]"""
    ego_start_distance: float = 25.0
    """the ego starts this far before the junction mouth [m]"""
    exit_distance: float = 20.0
    """success: this far into the westbound lane past the junction [m]"""
    spawn_range: list[float] = field(default_factory=lambda: [5.0, 120.0])
    """SVs start this far before the junction at reset [m]"""
    routes: RouteWeights = field(default_factory=RouteWeights)
    """relative frequency of each SV route"""
    pedestrians_per_crosswalk: int = 1
    """pedestrians on each crosswalk (across the side road and the main road's west arm)"""
    pedestrian_speed: list[float] = field(default_factory=lambda: [1.0, 1.5])
    """pedestrians' walking speeds, uniform [m/s]"""
    pedestrian_wait: list[float] = field(default_factory=lambda: [8.0, 25.0])
    """wait on the kerb before crossing back [s]"""
    crosswalk_width: float = 3.0
    """crosswalk width [m]"""
    kerb_width: float = 2.0
    """walkway beyond the carriageway on each side [m]"""
    pedestrian_approach_margin: float = 1.5
    """a pedestrian this close to the carriageway, walking to it, occupies the crosswalk [m]"""
    ego_crosswalk_stops: bool = True
    """the ego's speed controller at the decision level (highway-env's P-controller on the
    target speed) also brakes for the stop line of the nearest busy crosswalk ahead on its
    route, as every vehicle of the scene does (``JunctionRoad``: IDM towards the line, for a
    pedestrian on the carriageway or walking up to it); off: highway-env's MDP, where the ego
    is bound by no rule to stop for a crosswalk. The search's models plan with the same
    controller. Not in the closed loop, whose planner keeps its own clearance to the
    pedestrians (its search plans without it: ``bida.envs.convert.acting_params``). On by
    default: on development
    seeds 100000-100399 (8 SVs) BIDA's invasive actions fell from 85 to 16 and its collisions
    from 6 to 2, SAC's collisions from 73 to 1, each on networks trained in its MDP
    (docs/results.md, "The T's cells since a31e565")"""
    at_line_distance: float = 6.0
    """a collision of the ego this close to the junction mouth on the side road is "at_line"
    (the crosswalk and the give-way line; ``bida.envs.core.collision``) [m]"""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.lanes == 2, "lanes", f"the T has one lane each way (2), got {self.lanes}")
        require(
            self.sv_model == SVModel.idm,
            "sv_model",
            f"the T's vehicles keep their lanes (idm), got {self.sv_model}",
        )
        near, far = require_pair(self.spawn_range, "spawn_range")
        require(0 <= near < far <= self.arm_length, "spawn_range", "must lie within arm_length")
        slow, fast = require_pair(self.pedestrian_speed, "pedestrian_speed")
        require(0 < slow <= fast, "pedestrian_speed", "must be positive and ordered")
        require_pair(self.pedestrian_wait, "pedestrian_wait")
        require(self.pedestrians_per_crosswalk >= 0, "pedestrians_per_crosswalk", "must be >= 0")
        require(self.at_line_distance > 0, "at_line_distance", "must be > 0")
        require(
            0 < self.ego_start_distance < self.side_length,
            "ego_start_distance",
            "must lie on the side road",
        )
        weights = [getattr(self.routes, k) for k in RouteWeights.__dataclass_fields__]
        require(min(weights) >= 0 and sum(weights) > 0, "routes", "weights must be >= 0, not all 0")

    @property
    def ego_route_length(self) -> float:
        """The ego's route from the side road's far end to the exit point [m]: the side road, the
        left turn (``TJunction``'s quarter circle of radius mouth + lane_width / 2, the mouths
        lane_width + corner_radius from the junction centre), then exit_distance."""
        mouth = self.lane_width + self.corner_radius
        return self.side_length + math.pi / 2 * (mouth + self.lane_width / 2) + self.exit_distance

    @property
    def task_feature_bound(self) -> float:
        """The ego's route length over the sensing range: both task features are distances along
        that route (to the exit point, to the junction mouth) over the sensing range."""
        return self.ego_route_length / self.sensing_range
