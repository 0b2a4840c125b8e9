"""What both scenarios share: configuration, meta-actions, observation, reward, metrics.

A scenario is a highway-env ``AbstractEnv`` that simulates at ``simulation_frequency`` and
decides at ``policy_frequency``. Between two decisions it watches every simulation step: the
closest clearance to any road user, the surrounding vehicles the ego makes brake, collisions,
and the moment the task is complete (so ``task_time`` has the simulation's resolution).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pygame
import torch
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.graphics import EnvViewer
from highway_env.envs.common.observation import ObservationType

from bida.envs.core import collision, invasive
from bida.envs.core.config import ScenarioConfig, build_config
from bida.envs.core.metrics import box_clearance
from bida.envs.core.observation import observation_bounds, scenario_observation
from bida.envs.core.reward import TERMS, reward_terms, total_reward
from bida.envs.scenarios.pedestrians import Pedestrian, PedestrianGraphics
from bida.envs.scenarios.traffic import MetaActions
from bida.errors import ConfigError

KMH = 1 / 3.6

UNUSED_HIGHWAY_KEYS = ("observation", "action", "other_vehicles_type", "manual_control")
"""highway-env's config keys a scenario has no use for (its observation, meta-actions, traffic
and simulation loop are its own): not in its config, so setting one is an error, not a no-op."""


class ScenarioObservation(ObservationType):
    """The kinematic view of :mod:`bida.envs.core.observation`, read off the highway-env scene."""

    def space(self) -> spaces.Box:
        """A ``Box`` with the bounds the observation keeps (``observation_bounds``)."""
        low, high = (
            bound.to(torch.float32).numpy() for bound in observation_bounds(self.env.params)
        )
        return spaces.Box(low, high, dtype=np.float32)

    def observe(self) -> np.ndarray:
        env = self.env
        ego, others, present = env.road_user_tensors()
        obs = scenario_observation(
            env.params,
            ego,
            others,
            present,
            torch.as_tensor(env.task_features(), dtype=torch.float64),
            torch.tensor(env.heading_to_path(), dtype=torch.float64),
        )
        return obs.to(torch.float32).numpy()


class ScenarioViewer(EnvViewer):
    """highway-env's viewer, which draws ``road.vehicles`` and ``road.objects``, with the
    pedestrians (``road.pedestrians``, unknown to it) drawn on top."""

    def display(self) -> None:
        super().display()
        if not self.enabled or not self.env.pedestrians:
            return
        for pedestrian in self.env.pedestrians:
            PedestrianGraphics.display(pedestrian, self.sim_surface)
        if not self.offscreen:  # highway-env has shown the frame: show it again, with them
            self.screen.blit(self.sim_surface, (0, 0))
            pygame.display.flip()


class Scenario(AbstractEnv):
    """Base of bida's scenarios. Subclasses build the scene and define the task.

    ``config`` holds highway-env's rendering keys and the keys of the scenario's schema
    (``params_class``); ``params`` is the validated schema. As in highway-env, a change to
    ``env.config`` takes effect at the next ``reset``, validated as the constructor's config is.
    """

    params_class: ClassVar[type[ScenarioConfig]] = ScenarioConfig
    lateral_actions: ClassVar[bool] = True
    params: ScenarioConfig

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for key in UNUSED_HIGHWAY_KEYS:
            del config[key]
        config.update(dataclasses.asdict(cls.params_class()))
        return config

    def configure(self, config: dict | None) -> None:
        """Merge `config` into ``self.config`` and validate all of it (:meth:`_apply_config`)."""
        super().configure(config)
        self._apply_config()

    def _apply_config(self) -> None:
        """``params`` from ``self.config``: a key the scenario does not know, or a bad value,
        raises a :class:`ConfigError` naming it; the config then holds the validated values."""
        known = self.default_config()
        names = [f.name for f in dataclasses.fields(self.params_class)]
        unknown = sorted(set(self.config) - set(known))
        if unknown:
            theirs = ", ".join(k for k in known if k not in names)
            why = "not used by" if unknown[0] in UNUSED_HIGHWAY_KEYS else "unknown key for"
            raise ConfigError(
                unknown[0],
                f"{why} {type(self).__name__} (keys: {', '.join(names)}; highway-env's: {theirs})",
            )
        wanted = {k: self.config[k] for k in names}
        if getattr(self, "params", None) is None or wanted != dataclasses.asdict(self.params):
            self.params = build_config(self.params_class, wanted)
        self.config.update(dataclasses.asdict(self.params))

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """highway-env's reset (which merges ``options={"config": {...}}`` into the config),
        after applying the changes made to ``env.config`` since the last one."""
        self._apply_config()
        return super().reset(seed=seed, options=options)

    def render(self) -> np.ndarray | None:
        """highway-env's rendering, with the pedestrians drawn (:class:`ScenarioViewer`)."""
        if self.render_mode is not None and self.viewer is None:
            self.viewer = ScenarioViewer(self)
        return super().render()

    # --- spaces --------------------------------------------------------------------------
    def define_spaces(self) -> None:
        p = self.params
        self.observation_type = ScenarioObservation(self)
        self.action_type = MetaActions(
            self,
            accel_limits=tuple(p.ego_accel_limits),
            longitudinal=True,
            lateral=self.lateral_actions,
            target_speeds=np.asarray(p.ego_target_speeds_kmh) * KMH,
        )
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    @property
    def action_names(self) -> dict[int, str]:
        return dict(self.action_type.actions)

    # --- scene, to be built by subclasses ------------------------------------------------
    def _reset(self) -> None:
        self._build_scene()
        self.sim_time = 0.0
        self.episode = EpisodeMetrics()
        self.last_controls = (0.0, 0.0)
        self._decision = DecisionAccumulator()
        self.hard_braking: set[int] = set()
        self.forced: set[int] = set()  # road users (ids) forced now (bida.envs.core.invasive)
        self.counted_in: dict[int, int] = {}  # road user id -> manoeuvre + 1 last counted in
        self.manoeuvre_key, self.manoeuvre, self.manoeuvre_start = self._manoeuvre_key(), 0, 0.0

    def _build_scene(self) -> None:
        raise NotImplementedError

    def task_complete(self) -> bool:
        raise NotImplementedError

    def _after_road_step(self) -> None:
        """Hook after every simulation step of the road (the T removes departed vehicles)."""

    def task_features(self) -> np.ndarray:
        """Two numbers that tell the policy where the task stands (row 0 of the observation)."""
        raise NotImplementedError

    def reference_lanes(self) -> tuple[list, bool]:
        """The lanes the ego's reference path runs along (joined end to end) and whether the
        lower level may plan lateral offsets from it."""
        raise NotImplementedError

    def road_edges(self, lane_index) -> tuple[float, float] | None:
        """The carriageway's edges as lateral offsets [m] from the centre of `lane_index`
        (lower, upper), where the road is one straight carriageway; None elsewhere."""
        return None

    def view_window(self, ahead: float = 210.0) -> tuple[float, float, float, float]:
        """The part of the road worth showing, (x min, x max, y min, y max) [m]: where the
        episode plays, or up to `ahead` metres in front of the ego where the road is long (a
        whole highway drive is too thin a strip to read)."""
        raise NotImplementedError

    def caption(self) -> str:
        """One line that says what a drawing of the current scene shows."""
        raise NotImplementedError

    def autopilot(self):
        """A highway-env IDM vehicle at the ego's state that drives the ego's task by itself (the
        direct rule-based driver); not yet on the road."""
        raise NotImplementedError

    def heading_to_path(self) -> float:
        """The ego's heading relative to the lane or path it follows [rad]."""
        ego = self.vehicle
        return float(ego.lane.local_angle(ego.heading, ego.lane.local_coordinates(ego.position)[0]))

    def offroad(self) -> bool:
        return not self.vehicle.on_road

    def report_no_feasible_plan(self) -> None:
        """The lower level found no feasible trajectory for the current decision: an outcome
        (``R_success = no_feasible_plan_value``) that ends the episode after this step."""
        ep = self.episode
        if not (ep.crashed or ep.success):
            ep.no_feasible_plan = True

    @property
    def pedestrians(self) -> list:
        return getattr(self.road, "pedestrians", [])

    def road_users(self) -> list:
        """Every road user but the ego: vehicles, then pedestrians."""
        return [v for v in self.road.vehicles if v is not self.vehicle] + list(self.pedestrians)

    def road_user_tensors(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ego = self.vehicle
        users = self.road_users()
        ego_t = torch.tensor([*ego.position, ego.heading, ego.speed], dtype=torch.float64)
        rows = [[*u.position, u.heading, u.speed, float(isinstance(u, Pedestrian))] for u in users]
        others = torch.tensor(rows, dtype=torch.float64).reshape(len(users), 5)
        return ego_t, others, torch.ones(len(users), dtype=torch.bool)

    # --- simulation ----------------------------------------------------------------------
    def _simulate(self, action=None) -> None:
        frames = self.params.simulation_frequency // self.params.policy_frequency
        dt = 1.0 / self.params.simulation_frequency
        self._decision = DecisionAccumulator()
        if action is not None:
            self.action_type.act(action)
        for _ in range(frames):
            self._wrecks = {id(v) for v in self.road.vehicles if v.crashed}
            self.road.act()
            self.road.step(dt)
            self._after_road_step()
            self.steps += 1
            self.sim_time += dt
            self._watch_step()
            if self._is_terminated():
                break

    def _watch_step(self) -> None:
        ego, p, ep, dec = self.vehicle, self.params, self.episode, self._decision
        users = self.road_users()
        gaps = torch.full((0,), float("inf"), dtype=torch.float64)
        if users:
            ego_box = torch.tensor([*ego.position, ego.heading], dtype=torch.float64)
            boxes = torch.tensor([[*u.position, u.heading] for u in users], dtype=torch.float64)
            sizes = torch.tensor([[u.LENGTH, u.WIDTH] for u in users], dtype=torch.float64)
            ego_size = torch.tensor([ego.LENGTH, ego.WIDTH], dtype=torch.float64)
            gaps = box_clearance(ego_box, ego_size, boxes, sizes)
            distance = float(gaps.min())
        else:
            distance = p.sensing_range
        dec.min_distance = min(dec.min_distance, distance)
        ep.min_distance = min(ep.min_distance, distance)

        braking = 0.0
        giving_way = bool(invasive.giving_way(torch.tensor(self._ego_phase())))
        hard_now: set[int] = set()
        forcing: list[tuple] = []  # (road user, hard, holding, pedestrian, yielding, follower)
        for v in self.road.vehicles:
            if v is ego or v.crashed:
                continue
            a = float(v.action.get("acceleration", 0.0))
            if a >= 0.0 or np.linalg.norm(v.position - ego.position) > p.interaction_radius:
                continue
            yields, follows = self._ego_relation(v)
            if yields or follows:
                if not (follows and giving_way):
                    braking += a
                hard = a < p.invasive_decel
                if hard:
                    hard_now.add(id(v))
                if v.speed > p.invasive_min_speed:
                    holding = a < p.invasive_release
                    forcing.append((v, hard, holding, False, yields and not follows, follows))
        forcing += [
            (w, True, True, True, False, False) for w in self.pedestrians if ego in w.held_by
        ]
        ep.hard_braking_onsets += len(hard_now - self.hard_braking)
        self.hard_braking = hard_now
        if not ego.crashed:  # a contact is a collision, not also an invasive action
            self._count_invasive(forcing)
        dec.interaction_sum += braking
        dec.accel_sum += float(ego.action["acceleration"])
        dec.steering_sum += float(ego.action["steering"])
        dec.speed_sum += float(ego.speed)
        dec.substeps += 1

        offroad = self.offroad()
        dec.offroad |= offroad
        if (ego.crashed or offroad) and not ep.crashed:
            ep.crashed = True
            ep.collision = self._classify_collision(users, gaps, offroad)
        elif not ep.success and not ep.crashed and self.task_complete():
            ep.success = True
            ep.task_time = self.sim_time

    def _count_invasive(self, forcing: list[tuple]) -> None:
        """:mod:`bida.envs.core.invasive` over the road users `forcing` lists (the batched
        world's rule)."""
        p, ep, t = self.params, self.episode, torch.tensor
        key = self._manoeuvre_key()
        manoeuvre, start = invasive.advance_manoeuvre(
            t(key),
            t(self.manoeuvre_key),
            t(self.manoeuvre),
            t(self.manoeuvre_start, dtype=torch.float64),
            t(self.sim_time, dtype=torch.float64),
        )
        self.manoeuvre_key, self.manoeuvre, self.manoeuvre_start = key, int(manoeuvre), float(start)
        if not forcing:
            self.forced = set()
            return
        ids = [id(user) for user, *_ in forcing]
        flags = invasive.Forcing(*t([row[1:] for row in forcing], dtype=torch.bool).unbind(-1))
        accel = float(self.vehicle.action["acceleration"])
        ego = invasive.ego_now(t(self._ego_phase()), manoeuvre, self.sim_time - start, t(accel), p)
        forced, counted_in, counts = invasive.count(
            t([i in self.forced for i in ids]),
            t([self.counted_in.get(i, 0) for i in ids]),
            flags,
            ego,
        )
        self.forced = {i for i, f in zip(ids, forced.tolist(), strict=True) if f}
        self.counted_in.update(zip(ids, counted_in.tolist(), strict=True))
        ep.invasive = tuple(a + b for a, b in zip(ep.invasive, counts.tolist(), strict=True))

    def _classify_collision(self, users: list, gaps: torch.Tensor, offroad: bool) -> tuple:
        """(with, role, phase) codes of the ego's collision now (:mod:`bida.envs.core.collision`,
        the batched world's rule; a wreck: crashed before this simulation step)."""
        ego = self.vehicle
        pedestrian = torch.tensor([isinstance(u, Pedestrian) for u in users] or [False])
        gaps = gaps if users else torch.full((1,), float("inf"), dtype=torch.float64)
        index, kind = collision.partner(gaps, pedestrian, torch.tensor(offroad))
        role = 0
        if int(kind) == collision.WITH.index("pedestrian"):
            role = collision.PEDESTRIAN_ROLE + self.crosswalks.index(users[int(index)].crosswalk)
        elif int(kind) == collision.WITH.index("vehicle"):
            other = users[int(index)]
            t = lambda v: torch.tensor(float(v), dtype=torch.float64)  # noqa: E731
            priority, ego_priority = self._lane_priority(other), self._lane_priority(ego)
            role = collision.vehicle_role(
                t(other.position[0] - ego.position[0]),
                t(other.position[1] - ego.position[1]),
                t(ego.heading),
                t(other.heading),
                None if priority is None else t(priority),
                None if ego_priority is None else t(ego_priority),
                ego.LENGTH,
            )
            role = collision.wreck_role(role, torch.tensor(id(other) in self._wrecks))
        return int(kind), int(role), int(self._ego_phase())

    def _lane_priority(self, vehicle) -> float | None:
        """A vehicle's lane priority where priorities rank the road users (the T), else None."""
        return None

    def _ego_phase(self) -> int:
        """The ego's ``collision_phase`` code now."""
        raise NotImplementedError

    def _ego_relation(self, vehicle) -> tuple[bool, bool]:
        """(`vehicle` yields to the ego, the ego is its leader in its lane or target lane)."""
        ego = self.vehicle
        yields = (
            getattr(vehicle, "is_yielding", False) and getattr(vehicle, "yield_to", None) is ego
        )
        lanes = {vehicle.lane_index, getattr(vehicle, "target_lane_index", vehicle.lane_index)}
        follows = any(self.road.neighbour_vehicles(vehicle, lane)[0] is ego for lane in lanes)
        return bool(yields), follows

    def _manoeuvre_key(self) -> int:
        """What a change of marks a new ego manoeuvre (:mod:`bida.envs.core.invasive`)."""
        raise NotImplementedError

    # --- reward, termination, info -------------------------------------------------------
    def _rewards(self, action=None) -> dict[str, float]:
        dec, ep, p = self._decision, self.episode, self.params
        n = max(dec.substeps, 1)
        accel, steering = dec.accel_sum / n, dec.steering_sum / n
        last_accel, last_steering = self.last_controls
        t = torch.tensor
        terms = reward_terms(
            p.reward,
            collided=t(ep.crashed),
            completed=t(ep.success),
            no_feasible_plan=t(ep.no_feasible_plan),
            min_distance=t(min(dec.min_distance, p.sensing_range), dtype=torch.float64),
            offroad=t(dec.offroad),
            speed=t(dec.speed_sum / n, dtype=torch.float64),
            target_speed=p.speed_limit,
            delta_accel=t(accel - last_accel, dtype=torch.float64),
            delta_steering=t(steering - last_steering, dtype=torch.float64),
            interaction_accel=t(dec.interaction_sum / n, dtype=torch.float64),
        )
        terms["total"] = total_reward(p.reward, terms)
        return {k: float(v) for k, v in terms.items()}

    def _reward(self, action) -> float:
        """Eq. 3 for the decision just simulated (its terms go into ``info``)."""
        dec = self._decision
        dec.terms = self._rewards(action)
        n = max(dec.substeps, 1)
        self.last_controls = (dec.accel_sum / n, dec.steering_sum / n)
        return dec.terms["total"]

    def _is_terminated(self) -> bool:
        ep = self.episode
        return ep.crashed or ep.success or ep.no_feasible_plan

    def _is_truncated(self) -> bool:
        return self.time >= self.params.duration and not self._is_terminated()

    def _info(self, obs, action=None) -> dict:
        ep = self.episode
        terms = self._decision.terms or dict.fromkeys((*TERMS, "total"), 0.0)
        info = {
            "crashed": np.bool_(ep.crashed),
            "success": np.bool_(ep.success),
            "timeout": np.bool_(self._is_truncated()),
            "no_feasible_plan": np.bool_(ep.no_feasible_plan),
            "task_time": np.float32(ep.task_time),
            "invasive_actions": np.int64(ep.invasive_actions),
            **{key: np.int64(n) for key, n in zip(invasive.KEYS, ep.invasive, strict=True)},
            "hard_braking_onsets": np.int64(ep.hard_braking_onsets),
            **{key: np.int64(code) for key, code in zip(collision.KEYS, ep.collision, strict=True)},
            "min_distance": np.float32(self._decision.min_distance),
            "episode_min_distance": np.float32(ep.min_distance),
            "speed": np.float32(self.vehicle.speed),
            "sim_time": np.float32(self.sim_time),
        }
        info.update({f"reward_{k}": np.float32(v) for k, v in terms.items()})
        return info


@dataclass
class EpisodeMetrics:
    """Per-episode outcome, as the paper's tables count it."""

    crashed: bool = False
    success: bool = False
    no_feasible_plan: bool = False
    task_time: float = 0.0  # 0 until success (bida.envs.core.info)
    invasive: tuple[int, ...] = (0,) * len(invasive.CATEGORIES)  # per category
    hard_braking_onsets: int = 0  # the diagnostic count (bida.envs.core.invasive)
    min_distance: float = float("inf")
    collision: tuple[int, int, int] = (0, 0, 0)  # with, role, phase (bida.envs.core.collision)

    @property
    def invasive_actions(self) -> int:
        """Invasive actions of every category (:mod:`bida.envs.core.invasive`)."""
        return sum(self.invasive)


@dataclass
class DecisionAccumulator:
    """What the simulation steps of one decision add up to (inputs of the reward)."""

    min_distance: float = float("inf")
    interaction_sum: float = 0.0
    accel_sum: float = 0.0
    steering_sum: float = 0.0
    speed_sum: float = 0.0
    substeps: int = 0
    offroad: bool = False
    terms: dict[str, float] | None = None
