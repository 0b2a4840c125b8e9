"""What both batched worlds share: the decision loop, per-step watching, reward and info.

A world holds ``B`` scenes as a TensorDict of ``[B, N]`` road-user columns (column 0 the ego)
plus ``[B]`` episode fields. Subclasses draw scenes (`reset`), step the traffic one simulation
step (`_simulation_step`), and define the task (`_ego_task`, `observe`). The
watching and the reward are those of :class:`bida.envs.scenario.Scenario`, on tensors.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.core import collision, invasive
from bida.envs.core.config import ScenarioConfig
from bida.envs.core.metrics import box_clearance, braking_caused, count_onsets
from bida.envs.core.reward import reward_terms, total_reward
from bida.envs.core.units import KMH
from bida.envs.world.models import MODEL, next_target_speed, polygon_collision, speed_index


class EgoTask(NamedTuple):
    """The ego's task at some poses: row 0's task features ``[..., 2]``, its heading relative to
    its lane / path, off-road, task complete."""

    features: Tensor
    heading: Tensor
    offroad: Tensor
    complete: Tensor


class WorldEgoController(Protocol):
    """Drives the egos of a batched world with continuous controls (a lower level), as
    :class:`~bida.envs.scenarios.traffic.EgoController` drives highway-env's ego.

    ``decide`` is called once a meta-action has set every ego's target lane and speed;
    ``control`` at every simulation step returns (acceleration [m/s^2], steering [rad]) ``[B]``,
    which replace the worlds' own ego controllers (then clipped as highway-env clips them)."""

    def decide(self, world: World) -> None: ...

    def control(self, world: World) -> tuple[Tensor, Tensor]: ...


class World:
    """Base of the batched worlds; `step` takes one meta-action per scene (``[B]`` long).

    With an `ego_controller` attached, meta-actions only set the egos' targets and the
    controller drives them (:class:`WorldEgoController`); it may end episodes with
    :meth:`report_no_feasible_plan`."""

    faster: int
    slower: int
    n_actions: int

    def __init__(
        self,
        params: ScenarioConfig,
        batch: int,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        seed: int = 0,
        scene_seeds: Sequence[int] | None = None,
    ) -> None:
        """`batch` scenes of scenario config `params`, drawn from a generator seeded `seed` (or
        each from a generator of its own of `scene_seeds`: :meth:`reset`)."""
        self.p, self.batch, self.device, self.dtype = params, batch, torch.device(device), dtype
        self.generator = torch.Generator().manual_seed(seed)
        self.n = params.vehicles_count + 1
        self.walkers = 0  # pedestrians (a scenario's _setup may add them)
        self.target_speeds = (
            torch.tensor(params.ego_target_speeds_kmh, dtype=dtype, device=device) * KMH
        )
        self._eye = torch.eye(self.n, dtype=torch.bool, device=self.device)
        self._upper = torch.ones_like(self._eye).triu(1)
        self._sv = ~self._eye[0]  # every column but the ego's
        pairs = self._upper.nonzero(as_tuple=True)
        scenes = torch.arange(batch, device=self.device)[:, None].expand(-1, pairs[0].numel())
        self._all_pairs = (scenes, pairs[0].expand_as(scenes), pairs[1].expand_as(scenes))
        entries = torch.arange(batch * self.n, device=self.device)
        self._entries = (entries // self.n, entries % self.n)
        self.ego_controller: WorldEgoController | None = None
        self._no_plan = torch.zeros(batch, dtype=torch.bool, device=self.device)
        self._setup()
        self.state = self.empty_state()
        self.reset(seeds=scene_seeds)

    def _setup(self) -> None:
        """The scenario's constant tensors (road, routes, buffers), before the first scenes."""

    def empty_state(self, batch: int | None = None) -> TensorDict:
        """A zeroed state of `batch` scenes (the world's batch size by default)."""
        raise NotImplementedError

    def reset(self, mask: Tensor | None = None, seeds: Sequence[int] | None = None) -> None:
        """Draw new scenes where `mask` ([B] bool) is set (everywhere by default): from the
        world's generator, or with `seeds` (one per scene drawn) each from a generator of its
        own seed, so that a scene is its seed's whatever batch it is drawn in."""
        raise NotImplementedError

    def _draw(
        self,
        sample: Callable[[int, torch.Generator], TensorDict],
        count: int,
        seeds: Sequence[int] | None,
    ) -> TensorDict:
        """`count` scenes of `sample` (a scenario's ``sample_*_scene``) for :meth:`reset`."""
        if seeds is None:
            return sample(count, self.generator)
        seeds = list(seeds)
        if len(seeds) != count:
            raise ValueError(f"{len(seeds)} seeds for {count} scenes")
        return torch.cat([sample(1, torch.Generator().manual_seed(seed)) for seed in seeds])

    # --- state -----------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The scenes and the generator that draws the next ones (tensors only, so it saves with
        ``torch.save`` and loads with ``weights_only=True``): a resumed training run goes on
        exactly where it stopped."""
        return {"state": self.state.to_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, saved: dict) -> None:
        """Continue from :meth:`state_dict`'s scenes and generator."""
        state = TensorDict(saved["state"], batch_size=[self.batch], device=self.device)
        if set(state.keys(True, True)) != set(self.state.keys(True, True)):
            raise ValueError("the saved scenes are of another world (their fields differ)")
        self.state = state
        self.generator.set_state(saved["generator"])
        self.positions_changed()

    def _common_state(self, batch: int) -> dict[str, Tensor]:
        """Fields every world has, zeroed, for `batch` scenes."""
        n, f, dev = self.n, self.dtype, self.device
        zeros = lambda dtype=f: torch.zeros(batch, n, dtype=dtype, device=dev)  # noqa: E731
        return {
            "x": zeros(),
            "y": zeros(),
            "heading": zeros(),
            "speed": zeros(),
            "target_speed": zeros(),
            "delta": zeros(),
            "crashed": zeros(torch.bool),
            "impact": torch.zeros(batch, n, 2, dtype=f, device=dev),
            "impacted": zeros(torch.bool),
            "present": torch.ones(batch, n, dtype=torch.bool, device=dev),
            "steering": zeros(),
            "accel": zeros(),
            "hard_braking": zeros(torch.bool),
            "forced": torch.zeros(batch, n + self.walkers, dtype=torch.bool, device=dev),
            "counted_in": torch.zeros(batch, n + self.walkers, dtype=torch.long, device=dev),
            "manoeuvre_key": torch.full((batch,), -1, dtype=torch.long, device=dev),
            "manoeuvre": torch.zeros(batch, dtype=torch.long, device=dev),
            "manoeuvre_start": torch.zeros(batch, dtype=f, device=dev),
            "speed_index": torch.zeros(batch, dtype=torch.long, device=dev),
            "time": torch.zeros(batch, dtype=f, device=dev),
            "sim_time": torch.zeros(batch, dtype=f, device=dev),
            "success": torch.zeros(batch, dtype=torch.bool, device=dev),
            "task_time": torch.zeros(batch, dtype=f, device=dev),  # 0 until success
            "invasive": torch.zeros(batch, len(invasive.CATEGORIES), dtype=torch.long, device=dev),
            "hard_braking_onsets": torch.zeros(batch, dtype=torch.long, device=dev),
            "collision": torch.zeros(batch, 3, dtype=torch.long, device=dev),  # with, role, phase
            "episode_min_distance": torch.full((batch,), float("inf"), dtype=f, device=dev),
            "last_controls": torch.zeros(batch, 2, dtype=f, device=dev),
        }

    def _state(self, fields: dict[str, Tensor], batch: int) -> TensorDict:
        return TensorDict(fields, batch_size=[batch], device=self.device)

    def _speed_index(self, speed: Tensor) -> Tensor:
        return speed_index(self.target_speeds, speed)

    def _where(self, condition: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The (scene, vehicle) entries where `condition` [B, N] holds, as flat indices `b`,
        `i` and a mask of those that hold: on the CPU only those (all true), on an accelerator
        :meth:`_every_entry` (asking which would synchronise the device)."""
        if self.device.type == "cpu":
            b, i = condition.nonzero(as_tuple=True)
            return b, i, torch.ones_like(b, dtype=torch.bool)
        return self._every_entry(condition)

    def _every_entry(self, condition: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Every (scene, vehicle) entry as flat indices, `condition` [B, N] their mask."""
        b, i = self._entries
        return b, i, condition.flatten()

    def _work(self, condition: Tensor) -> bool:
        """Whether optional work is needed: on the CPU skip it when `condition` is all false; on
        an accelerator always do it (asking would synchronise the device)."""
        return self.device.type != "cpu" or bool(condition.any())

    # --- decisions ---------------------------------------------------------------------------
    def _apply_speed_action(self, action: Tensor) -> None:
        s = self.state
        s["speed_index"], s["target_speed"][:, 0] = next_target_speed(
            self.target_speeds,
            s["speed"][:, 0],
            s["speed_index"],
            s["target_speed"][:, 0],
            action == self.faster,
            action == self.slower,
        )

    def _apply_meta_action(self, action: Tensor) -> None:
        self._apply_speed_action(action)

    def step(self, action: Tensor) -> dict[str, Tensor]:
        """One decision in every scene; returns observation, reward, done flags and info.
        An action outside ``[0, n_actions)`` (e.g. a network trained on the other scenario) is
        a ValueError."""
        legal = ((action >= 0) & (action < self.n_actions)).all()
        if action.device.type != "cpu":  # no host synchronisation: the device asserts
            torch._assert_async(legal, f"actions must lie in [0, {self.n_actions})")
        elif not legal:
            raise ValueError(
                f"actions must lie in [0, {self.n_actions}), got {action.unique().tolist()}"
            )
        p, s = self.p, self.state
        frames = p.simulation_frequency // p.policy_frequency
        dt = 1.0 / p.simulation_frequency
        unset = s["manoeuvre_key"] < 0  # a new scene: its first manoeuvre starts now
        s["manoeuvre_key"] = torch.where(unset, self._manoeuvre_key(), s["manoeuvre_key"])
        self._apply_meta_action(action.to(self.device))
        self._no_plan = torch.zeros_like(self._no_plan)
        if self.ego_controller is not None:
            self.ego_controller.decide(self)
        acc = _Accumulator(self.batch, self.dtype, self.device)
        acc.crashed = s["crashed"][:, 0].clone()
        running = torch.ones(self.batch, dtype=torch.bool, device=self.device)
        for _ in range(frames):
            wrecks = s["crashed"].clone()
            self._simulation_step(dt)
            s["sim_time"] = s["sim_time"] + dt * running
            self._watch(acc, running, wrecks)
            acc.crashed |= running & s["crashed"][:, 0]
            running = running & ~s["crashed"][:, 0] & ~s["success"] & ~self._no_plan
        s["time"] = s["time"] + 1.0 / p.policy_frequency
        return self._outcome(acc)

    def _simulation_step(self, dt: float) -> None:
        raise NotImplementedError

    # --- what a lower level reads (bida.motion.scene.WorldScene) ----------------------------
    network: object
    """highway-env's ``RoadNetwork`` of the scenes' road"""
    crosswalk_stops: dict
    """lane index -> [(crosswalk, stop line along the lane [m])], as ``JunctionRoad``'s"""

    def lane_index(self, lane: Tensor | int) -> tuple[str, str, int]:
        """highway-env's index of the world's lane number `lane`."""
        raise NotImplementedError

    def reference_lanes(self, index: int) -> tuple[list, bool]:
        """The lanes of scene `index`'s reference path, and whether lateral offsets are
        sampled (the scenario's ``reference_lanes``)."""
        raise NotImplementedError

    def road_edges(self, index: int) -> tuple[float, float] | None:
        """The carriageway's edges from scene `index`'s target lane (the scenario's)."""
        raise NotImplementedError

    def hold_steering(self) -> Tensor:
        """The egos' lane keeping on their current lanes ``[B]`` (highway-env's
        ``steering_control(lane_index)``)."""
        return self._steering(self.state["lane"])[:, 0]

    def _steering(self, target: Tensor) -> Tensor:
        """Every vehicle's lane-keeping steering towards the `target` lanes ``[B, N]``."""
        raise NotImplementedError

    def report_no_feasible_plan(self, scenes: Tensor) -> None:
        """The lower level found no feasible trajectory in `scenes` ``[B]`` (bool) for the
        current decision: an outcome (``R_success = no_feasible_plan_value``) that ends those
        episodes still running after this step, as the highway-env scenarios'."""
        s = self.state
        self._no_plan = self._no_plan | (scenes & ~s["crashed"][:, 0] & ~s["success"])

    @property
    def no_feasible_plan(self) -> Tensor:
        """Scenes ``[B]`` told during the current decision that no plan is feasible."""
        return self._no_plan

    def _controlled_ego(self, steering: Tensor, accel: Tensor) -> tuple[Tensor, Tensor]:
        """Every vehicle's (steering, acceleration) ``[B, N]`` with the ego's column from the
        attached controller, when there is one."""
        if self.ego_controller is None:
            return steering, accel
        ego_accel, ego_steering = self.ego_controller.control(self)
        column = lambda value, ego: torch.cat([ego.to(value)[:, None], value[:, 1:]], 1)  # noqa: E731
        return column(steering, ego_steering), column(accel, ego_accel)

    def positions_changed(self) -> None:
        """Forget what was computed from the road users' positions: the worlds call it when
        they move them, and so must code that edits ``state``'s positions from outside."""
        raise NotImplementedError

    # --- physics shared by both worlds -------------------------------------------------------
    def _apply_impacts(self) -> None:
        """Last step's collision impulses push the vehicles apart and crash them (highway-env's
        ``Vehicle.step``)."""
        s = self.state
        s["x"] = s["x"] + s["impact"][..., 0]
        s["y"] = s["y"] + s["impact"][..., 1]
        s["crashed"] = s["crashed"] | s["impacted"]
        s["impact"] = torch.zeros_like(s["impact"])
        s["impacted"] = torch.zeros_like(s["impacted"])

    def _collide(self, dt: float) -> None:
        """highway-env's ``Road.step`` collisions between vehicles: boxes that overlap crash;
        boxes that will overlap within `dt` get half the separating translation each, applied at
        the next step (the later pair wins, as highway-env overwrites ``impact``). On the CPU
        only pairs passing highway-env's distance pre-check are tested; on an accelerator all."""
        s = self.state
        x, y, h, v = s["x"], s["y"], s["heading"], s["speed"]
        both = s["present"][:, :, None] & s["present"][:, None] & self._upper
        diagonal = math.hypot(MODEL.length, MODEL.width)
        near = torch.hypot(x[:, None] - x[:, :, None], y[:, None] - y[:, :, None]) <= (
            diagonal + v[:, :, None] * dt
        )
        if self.device.type == "cpu":
            b, i, j = (both & near).nonzero(as_tuple=True)
            valid = torch.ones_like(b, dtype=torch.bool)
        else:
            b, i, j = (index.flatten() for index in self._all_pairs)
            valid = (both & near)[b, i, j]
        velocity = torch.stack([v * torch.cos(h), v * torch.sin(h)], -1) * dt
        intersecting, will, translation = polygon_collision(
            (x[b, i], y[b, i], h[b, i]),
            (x[b, j], y[b, j], h[b, j]),
            velocity[b, i],
            velocity[b, j],
            MODEL.length,
            MODEL.width,
        )
        hit, will = intersecting & valid, will & valid
        crashed = torch.zeros_like(s["crashed"])  # index_put with repeats: write True only
        crashed[b[hit], i[hit]] = True
        crashed[b[hit], j[hit]] = True
        s["crashed"] = s["crashed"] | crashed
        vehicle, partner = torch.cat([i, j]), torch.cat([j, i])
        scene, push = torch.cat([b, b]), torch.cat([translation, -translation]) / 2
        partner = torch.where(torch.cat([will, will]), partner, -1)
        winner = torch.full((self.batch * self.n,), -1, dtype=torch.long, device=self.device)
        flat = scene * self.n + vehicle
        winner = winner.scatter_reduce(0, flat, partner, "amax")
        chosen = (partner >= 0) & (winner[flat] == partner)
        impact = s["impact"].reshape(-1, 2)
        impact[flat[chosen]] = push[chosen]
        impacted = torch.zeros(self.batch * self.n, dtype=torch.bool, device=self.device)
        impacted[flat[chosen]] = True
        s["impact"] = impact.reshape(self.batch, self.n, 2)
        s["impacted"] = impacted.reshape(self.batch, self.n)

    # --- watching ----------------------------------------------------------------------------
    def _other_boxes(self) -> tuple[Tensor, Tensor, Tensor]:
        """Boxes (x, y, heading) ``[B, M, 3]``, sizes ``[B, M, 2]`` and presence ``[B, M]`` of
        every road user but the ego (the T adds its pedestrians)."""
        s = self.state
        boxes = torch.stack([s["x"][:, 1:], s["y"][:, 1:], s["heading"][:, 1:]], -1)
        size = torch.tensor([MODEL.length, MODEL.width], dtype=self.dtype, device=self.device)
        return boxes, size.expand(self.batch, self.n - 1, 2), s["present"][:, 1:]

    def _gaps(self) -> Tensor:
        """Gaps [m] ``[B, M]`` from the ego's box to every other road user's (inf if absent)."""
        s = self.state
        boxes, sizes, present = self._other_boxes()
        ego_box = torch.stack([s["x"][:, 0], s["y"][:, 0], s["heading"][:, 0]], -1)
        size = torch.tensor([MODEL.length, MODEL.width], dtype=self.dtype, device=self.device)
        gaps = box_clearance(ego_box, size.expand(self.batch, 2), boxes, sizes)
        return torch.where(present, gaps, torch.full_like(gaps, float("inf")))

    def _clearance(self, gaps: Tensor) -> Tensor:
        """Gap [m] to the nearest other road user (sensing range if none)."""
        if gaps.shape[1] == 0:
            return torch.full(
                (self.batch,), self.p.sensing_range, dtype=self.dtype, device=self.device
            )
        return gaps.amin(-1)

    def _classify_collision(
        self, gaps: Tensor, offroad: Tensor, phase: Tensor, wrecks: Tensor
    ) -> Tensor:
        """``[B, 3]`` codes (with, role, the ego's `phase`) of a collision now
        (:mod:`bida.envs.core.collision`; `wrecks` ``[B, N]``: crashed before this step)."""
        s = self.state
        vehicles = self.n - 1
        pedestrian = (torch.arange(gaps.shape[1], device=self.device) >= vehicles).expand_as(gaps)
        if gaps.shape[1] == 0:  # nobody else on the road
            gaps = torch.full((self.batch, 1), float("inf"), dtype=self.dtype, device=self.device)
            pedestrian = torch.zeros_like(gaps, dtype=torch.bool)
        index, kind = collision.partner(gaps, pedestrian, offroad)
        other = (index + 1).clamp(max=self.n - 1)[:, None]  # its vehicle column
        pick = lambda key: s[key].gather(1, other)[:, 0]  # noqa: E731
        priority = self._lane_priority()
        role = collision.vehicle_role(
            pick("x") - s["x"][:, 0],
            pick("y") - s["y"][:, 0],
            s["heading"][:, 0],
            pick("heading"),
            None if priority is None else priority.gather(1, other)[:, 0],
            None if priority is None else priority[:, 0],
            MODEL.length,
        )
        role = collision.wreck_role(role, wrecks.gather(1, other)[:, 0])
        walker = (index - vehicles).clamp(min=0)
        role = torch.where(
            kind == collision.WITH.index("pedestrian"), self._walker_role(walker), role
        )
        role = torch.where(kind == collision.WITH.index("offroad"), 0, role)
        return torch.stack([kind, role, phase], -1)

    def _lane_priority(self) -> Tensor | None:
        """Lane priorities ``[B, N]`` of every vehicle where they rank the road users (the T),
        else None."""
        return None

    def _walker_role(self, walker: Tensor) -> Tensor:
        """``collision_role`` codes of pedestrians ``[B]`` (the T's)."""
        return torch.zeros_like(walker)

    def _ego_phase(self, task: EgoTask) -> Tensor:
        """``collision_phase`` codes ``[B]`` of the ego now, in its `task`."""
        raise NotImplementedError

    def _ego_relation(self) -> tuple[Tensor, Tensor]:
        """(vehicles ``[B, N]`` yielding to the ego, vehicles whose leader is the ego)."""
        raise NotImplementedError

    def _manoeuvre_key(self) -> Tensor:
        """What a change of marks a new ego manoeuvre ``[B]`` (:mod:`bida.envs.core.invasive`)."""
        raise NotImplementedError

    def _held_walkers(self) -> Tensor:
        """Pedestrians ``[B, P]`` the ego held back at this step."""
        return torch.zeros(self.batch, 0, dtype=torch.bool, device=self.device)

    def _ego_task(self) -> EgoTask:
        """The ego's task in every scene (features, relative heading, off-road, complete)."""
        raise NotImplementedError

    def _watch(self, acc: _Accumulator, running: Tensor, wrecks: Tensor) -> None:
        s, p = self.state, self.p
        gaps = self._gaps()
        clearance = self._clearance(gaps)
        acc.min_distance = torch.where(
            running, torch.minimum(acc.min_distance, clearance), acc.min_distance
        )
        s["episode_min_distance"] = torch.where(
            running, torch.minimum(s["episode_min_distance"], clearance), s["episode_min_distance"]
        )
        yields, follows = self._ego_relation()
        caused = s["present"] & ~s["crashed"] & (yields | follows)
        dx, dy = s["x"] - s["x"][:, :1], s["y"] - s["y"][:, :1]
        braking = braking_caused(s["accel"], caused, dx, dy, p.interaction_radius)
        braking[:, 0] = False
        hard = braking & (s["accel"] < p.invasive_decel)
        s["hard_braking_onsets"] = (
            s["hard_braking_onsets"] + count_onsets(s["hard_braking"], hard) * running
        )
        s["hard_braking"] = torch.where(running[:, None], hard, s["hard_braking"])
        task = self._ego_task()
        phase = self._ego_phase(task)
        touched = s["crashed"][:, 0]  # a contact is a collision, not also an invasive action
        self._count_invasive(braking, yields, follows, phase, running & ~touched)
        zero = torch.zeros_like(s["accel"])
        live = running.to(self.dtype)
        charged = braking & ~(follows & invasive.giving_way(phase)[:, None])
        acc.interaction += torch.where(charged, s["accel"], zero).sum(-1) * live
        acc.accel += s["accel"][:, 0] * live
        acc.steering += s["steering"][:, 0] * live
        acc.speed += s["speed"][:, 0] * live
        acc.substeps += live
        offroad = task.offroad
        acc.offroad |= offroad & running
        s["crashed"][:, 0] |= offroad & running
        first = running & s["crashed"][:, 0] & (s["collision"][:, 0] == 0)
        if self._work(first):
            codes = self._classify_collision(gaps, offroad, phase, wrecks)
            s["collision"] = torch.where(first[:, None], codes, s["collision"])
        complete = running & ~s["crashed"][:, 0] & task.complete
        s["task_time"] = torch.where(complete & ~s["success"], s["sim_time"], s["task_time"])
        s["success"] = s["success"] | complete

    def _count_invasive(
        self, braking: Tensor, yields: Tensor, follows: Tensor, phase: Tensor, running: Tensor
    ) -> None:
        """:mod:`bida.envs.core.invasive` over the vehicles ``[B, N]`` braking because of the
        ego and the pedestrians it holds back."""
        s, p = self.state, self.p
        key = self._manoeuvre_key()
        manoeuvre, start = invasive.advance_manoeuvre(
            key,
            s["manoeuvre_key"],
            s["manoeuvre"],
            s["manoeuvre_start"],
            s["sim_time"],
        )
        held = self._held_walkers()
        no_walker = torch.zeros_like(held)
        braking = braking & (s["speed"] > p.invasive_min_speed)
        forcing = invasive.Forcing(
            hard=torch.cat([braking & (s["accel"] < p.invasive_decel), held], 1),
            holding=torch.cat([braking & (s["accel"] < p.invasive_release), held], 1),
            pedestrian=torch.cat([torch.zeros_like(braking), ~no_walker], 1),
            yielding=torch.cat([braking & yields & ~follows, no_walker], 1),
            follower=torch.cat([braking & follows, no_walker], 1),
        )
        ego = invasive.ego_now(phase, manoeuvre, s["sim_time"] - start, s["accel"][:, 0], p)
        forced, counted_in, counts = invasive.count(s["forced"], s["counted_in"], forcing, ego)
        live = running[:, None]
        s["forced"] = torch.where(live, forced, s["forced"])
        s["counted_in"] = torch.where(live, counted_in, s["counted_in"])
        s["invasive"] = s["invasive"] + counts * live
        s["manoeuvre_key"] = torch.where(running, key, s["manoeuvre_key"])
        s["manoeuvre"] = torch.where(running, manoeuvre, s["manoeuvre"])
        s["manoeuvre_start"] = torch.where(running, start, s["manoeuvre_start"])

    def _outcome(self, acc: _Accumulator) -> dict[str, Tensor]:
        s, p = self.state, self.p
        n = acc.substeps.clamp(min=1)
        controls = torch.stack([acc.accel / n, acc.steering / n], -1)
        delta = controls - s["last_controls"]
        s["last_controls"] = controls
        crashed = acc.crashed  # a contact after the episode ended (a success) is not its outcome
        terms = reward_terms(
            p.reward,
            collided=crashed,
            completed=s["success"],
            no_feasible_plan=self._no_plan,
            min_distance=acc.min_distance.clamp(max=p.sensing_range),
            offroad=acc.offroad,
            speed=acc.speed / n,
            target_speed=p.speed_limit,
            delta_accel=delta[:, 0],
            delta_steering=delta[:, 1],
            interaction_accel=acc.interaction / n,
        )
        terminated = crashed | s["success"] | self._no_plan
        truncated = (s["time"] >= p.duration) & ~terminated
        info = {
            "crashed": crashed,
            "success": s["success"].clone(),
            "timeout": truncated,
            "no_feasible_plan": self._no_plan.clone(),
            "task_time": s["task_time"].clone(),
            "invasive_actions": s["invasive"].sum(-1),
            **{key: s["invasive"][:, k].clone() for k, key in enumerate(invasive.KEYS)},
            "hard_braking_onsets": s["hard_braking_onsets"].clone(),
            **{key: s["collision"][:, k].clone() for k, key in enumerate(collision.KEYS)},
            "min_distance": acc.min_distance,
            "episode_min_distance": s["episode_min_distance"].clone(),
            "speed": s["speed"][:, 0].clone(),
        }
        info.update({f"reward_{k}": v for k, v in terms.items()})
        return {
            "observation": self.observe(),
            "reward": total_reward(p.reward, terms),
            "terminated": terminated,
            "truncated": truncated,
            **info,
        }

    def observe(self) -> Tensor:
        raise NotImplementedError


class _Accumulator:
    """What a decision's simulation steps add up to, per scene."""

    def __init__(self, batch: int, dtype: torch.dtype, device: torch.device) -> None:
        z = lambda: torch.zeros(batch, dtype=dtype, device=device)  # noqa: E731
        self.min_distance = torch.full((batch,), float("inf"), dtype=dtype, device=device)
        self.interaction, self.accel, self.steering, self.speed, self.substeps = (
            z(),
            z(),
            z(),
            z(),
            z(),
        )
        self.offroad = torch.zeros(batch, dtype=torch.bool, device=device)
        self.crashed = torch.zeros(batch, dtype=torch.bool, device=device)  # while running
