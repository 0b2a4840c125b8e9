"""Rule-based egos, the paper's MOBIL / IDM baselines, as policies over the meta-actions.

* highway: MOBIL towards the target lane (highway-env's safety criterion: the new follower must
  not brake harder than ``LANE_CHANGE_MAX_BRAKING_IMPOSED``, nor the ego behind its new leader);
  while there is no gap, the ego falls in behind whoever blocks it; IDM for speed;
* T-intersection: IDM along the turn path, waiting before the side road's crosswalk until the
  traffic leaves a gap of ``critical_gap_s`` seconds and the exit crosswalk is clear.

The IDM / MOBIL parameters are highway-env's (through :class:`SurroundingVehicle`). A
:class:`RuleDriver` reads the highway-env scene of a scenario (``env.unwrapped``) and returns an
action index; :func:`take_over` instead hands the ego itself to highway-env's IDM / MOBIL.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import gymnasium as gym

from bida.envs.core.registry import register_gym_ids, scenario_spec
from bida.envs.scenarios.base import Scenario
from bida.envs.scenarios.traffic import SurroundingVehicle
from bida.motion.closed_loop import EpisodeTrace, LowerLevel, run_episode
from bida.motion.config import MotionConfig, load_motion_config

if TYPE_CHECKING:
    from bida.envs.scenarios.highway import HighwayScenario
    from bida.envs.scenarios.intersection import IntersectionScenario
from bida.errors import require


@dataclass
class RuleConfig:
    """Thresholds of the rule-based drivers (``rule.*`` in the config): MOBIL on the highway,
    IDM + gap acceptance at the T."""

    brake_below: float = -0.5
    """IDM acceleration below which the driver picks SLOWER [m/s^2]"""
    accelerate_above: float = 0.5
    """IDM acceleration above which the driver picks FASTER [m/s^2]"""
    critical_gap_s: float = 5.0
    """T: accepted time gap to the conflict point [s]"""
    conflict_range: float = 80.0
    """T: vehicles farther than this are ignored [m]"""
    stop_margin: float = 1.0
    """T: wait this far before the side road's crosswalk [m]"""
    max_braking_imposed: float | None = None
    """highway: MOBIL's b_safe [m/s^2]; null = highway-env's value"""
    direct: bool = False
    """true: highway-env's IDM / MOBIL drive the ego itself (no meta-actions)"""

    def __post_init__(self) -> None:
        require(
            self.brake_below < self.accelerate_above, "brake_below", "must be < accelerate_above"
        )
        require(self.critical_gap_s > 0, "critical_gap_s", "must be > 0")


class RuleDriver:
    """Picks the meta-action a rule-based driver would take in a scenario's current scene."""

    def __init__(self, cfg: RuleConfig | None = None) -> None:
        self.cfg = cfg or RuleConfig()

    def __call__(self, env: Scenario) -> int:
        env = env.unwrapped
        drive = {"highway": self._highway, "intersection": self._intersection}
        return drive[scenario_spec(env.params).name](env)

    # --- shared --------------------------------------------------------------------------
    @staticmethod
    def _idm_shadow(env: Scenario) -> SurroundingVehicle:
        """An IDM vehicle at the ego's state, wishing for the speed limit. It is not on the road:
        look its neighbours up as the ego's (``road.neighbour_vehicles(env.vehicle, ...)``)."""
        ego = env.vehicle
        shadow = SurroundingVehicle(env.road, ego.position.copy(), ego.heading, ego.speed)
        shadow.target_speed = env.params.speed_limit
        return shadow

    @staticmethod
    def _follow(shadow: SurroundingVehicle, ego, lanes) -> float:
        """IDM acceleration behind the nearest leader on any of `lanes` (measured along each)."""
        network = shadow.road.network
        accelerations = []
        for lane_index in lanes:
            shadow.lane = network.get_lane(lane_index)
            leader = shadow.road.neighbour_vehicles(ego, lane_index)[0]
            accelerations.append(shadow.acceleration(shadow, leader))
        shadow.lane = ego.lane
        return min(accelerations)

    def _speed_action(self, env: Scenario, acceleration: float) -> int:
        index = env.action_type.actions_indexes
        ego = env.vehicle
        if acceleration < self.cfg.brake_below and ego.speed_index > 0:
            return index["SLOWER"]
        if (
            acceleration > self.cfg.accelerate_above
            and ego.speed_index < ego.target_speeds.size - 1
        ):
            return index["FASTER"]
        return index["IDLE"]

    # --- highway: MOBIL towards the target lane ------------------------------------------
    def _highway(self, env: HighwayScenario) -> int:
        ego = env.vehicle
        shadow = self._idm_shadow(env)
        current = ego.lane_index[2]
        lanes = {ego.lane_index, ego.target_lane_index}
        acceleration = self._follow(shadow, ego, lanes)
        if current != env.target_lane and ego.target_lane_index == ego.lane_index:
            step = 1 if env.target_lane > current else -1
            side = (ego.lane_index[0], ego.lane_index[1], current + step)
            blocker = self._lane_change_blocker(shadow, ego, side)
            if blocker is None:
                return env.action_type.actions_indexes["LANE_RIGHT" if step > 0 else "LANE_LEFT"]
            # no gap yet: fall in behind whoever blocks it (the wanted lane's leader or follower)
            acceleration = min(acceleration, shadow.acceleration(shadow, blocker))
        return self._speed_action(env, acceleration)

    def _lane_change_blocker(self, shadow: SurroundingVehicle, ego, lane_index):
        """The vehicle that makes moving into `lane_index` unsafe by MOBIL's criterion (someone
        would brake harder than b_safe) or by overlap; None when it is safe."""
        b_safe = self.cfg.max_braking_imposed
        limit = -(shadow.LANE_CHANGE_MAX_BRAKING_IMPOSED if b_safe is None else b_safe)
        leader, follower = shadow.road.neighbour_vehicles(ego, lane_index)
        if follower is not None and (
            shadow.lane_distance_to(follower) > -shadow.LENGTH
            or shadow.acceleration(follower, shadow) < limit
        ):
            return follower
        if leader is not None and (
            shadow.lane_distance_to(leader) < shadow.LENGTH
            or shadow.acceleration(shadow, leader) < limit
        ):
            return leader
        return None

    # --- T-intersection: IDM with gap acceptance -----------------------------------------
    def _intersection(self, env: IntersectionScenario) -> int:
        ego, road = env.vehicle, env.road
        shadow = self._idm_shadow(env)
        route = env.junction.ego_route
        lanes = [ego.lane_index]
        if ego.lane_index in route[:-1]:
            lanes.append(route[route.index(ego.lane_index) + 1])
        acceleration = self._follow(shadow, ego, lanes)
        crosswalk = road.distance_to_occupied_crosswalk(ego)
        if crosswalk is not None:
            acceleration = min(acceleration, shadow.idm_acceleration_to_stop(crosswalk))
        travelled, _ = env.route_progress()
        to_wait_line = env.wait_line() - self.cfg.stop_margin - travelled
        if to_wait_line > -self.cfg.stop_margin and not self._gap_accepted(env):
            stop = shadow.idm_acceleration_to_stop(max(to_wait_line, 0.0))
            acceleration = min(acceleration, stop)
        return self._speed_action(env, acceleration)

    def _gap_accepted(self, env: IntersectionScenario) -> bool:
        """Every main-road vehicle has passed its conflict point with the ego, or reaches it in
        more than `critical_gap_s`; nobody turns across the junction; the exit crosswalk is clear.

        Conflict points: eastbound traffic where the ego crosses it (the junction centre),
        westbound traffic where the ego merges into its lane (the west mouth). A vehicle's turn
        signal is its route's destination.
        """
        ego, cfg, mouth = env.vehicle, self.cfg, env.junction.mouth
        exit_crosswalk = next(cw for cw in env.crosswalks if cw.name == "west")
        if env.road.crosswalk_occupied(exit_crosswalk):
            return False
        into_side = ("Sj", "S", 0)
        for v in env.road.vehicles:
            _from, _to = v.lane_index[:2]
            if v is ego or "S" in (_from, _to) or _to in ("W", "E"):
                continue
            turning = getattr(v, "destination_lane", None) == into_side
            if _to == "Sj":
                if _from == "Ej":
                    return False  # turning left across the ego's path right now
                continue
            if _from in ("W", "Wj"):
                if turning:
                    continue  # right turn into the side road: never crosses the ego's path
                distance = -v.position[0]
            else:
                distance = v.position[0] - (0.0 if turning else -mouth)
            if distance < -v.LENGTH:
                continue
            if distance < cfg.conflict_range and distance / max(v.speed, 0.1) < cfg.critical_gap_s:
                return False
        return True


def take_over(env: Scenario) -> None:
    """Make the ego a direct rule-based driver: highway-env's IDM (+ MOBIL towards the target
    lane on the highway; priority yielding and pedestrian stops at the T) drives it at the
    simulation rate, and the meta-actions passed to ``env.step`` are ignored from then on."""
    u = env.unwrapped
    old, ego = u.vehicle, u.autopilot()
    ego.target_speed = u.params.speed_limit
    u.road.vehicles[u.road.vehicles.index(old)] = ego
    u.controlled_vehicles = [ego]


def rule_episodes(
    scenario: str,
    episodes: int,
    seed: int = 0,
    config: dict | None = None,
    motion: MotionConfig | None = None,
) -> list[EpisodeTrace]:
    """`episodes` seeded episodes (seed, seed + 1, ...) of the rule-based decision-maker through
    planner + MPC on scenario ``highway`` or ``intersection`` (scenario `config` overrides)."""
    register_gym_ids()
    env = gym.make(scenario_spec(scenario).gym_id, config=config or {})
    lower = LowerLevel(motion or load_motion_config())
    driver = RuleDriver()
    traces = [run_episode(env, driver, lower, seed + i) for i in range(episodes)]
    env.close()
    return traces
