"""The highway scenario as a batched torch world: ``B`` scenes stepped at once.

Same scene distribution (:mod:`bida.envs.spawn`), vehicle models (:mod:`.models`), meta-actions,
observation, reward and metrics as :class:`bida.envs.highway.HighwayScenario`. Road users are
columns of ``[B, N]`` tensors, column 0 the ego. Not modelled: highway-env's collision *impulse*
(colliding boxes are pushed apart); a collision still ends the ego's episode.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.core import collision
from bida.envs.core.config import HighwayConfig
from bida.envs.core.observation import scenario_observation
from bida.envs.core.spawn import sample_highway_scene
from bida.envs.scenarios.roads import highway_edges, highway_network
from bida.envs.world.base import EgoTask, World
from bida.envs.world.models import (
    MODEL,
    NEIGHBOUR_MARGIN,
    bicycle_step,
    clip_actions,
    desired_gap,
    gather,
    idm_acceleration,
    lane_keeping_steering,
    wrap_to_pi,
)

LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER = range(5)


class HighwayWorld(World):
    """``B`` highway scenes; `step` takes one meta-action per scene (``[B]`` long)."""

    faster, slower = FASTER, SLOWER
    n_actions = 5

    p: HighwayConfig

    def _setup(self) -> None:
        p = self.p
        self.network = highway_network(p.lanes, p.lane_width, p.road_length, p.speed_limit)
        self.crosswalk_stops: dict = {}
        self._cache: dict[str, Tensor] | None = None
        self._rows = torch.arange(self.batch, device=self.device)[:, None]  # [B, 1]
        self._columns = torch.arange(self.n, device=self.device)  # [N]

    # --- state -----------------------------------------------------------------------------
    def empty_state(self, batch: int | None = None) -> TensorDict:
        """A zeroed state of `batch` scenes (the world's batch size by default)."""
        b = self.batch if batch is None else batch
        fields = self._common_state(b)
        zeros = lambda dtype: torch.zeros(b, self.n, dtype=dtype, device=self.device)  # noqa: E731
        fields.update(
            lane=zeros(torch.long),
            target_lane=zeros(torch.long),
            timer=zeros(self.dtype),
            lane_changes=zeros(torch.bool),
            task_lane=torch.zeros(b, dtype=torch.long, device=self.device),
        )
        return self._state(fields, b)

    def reset(self, mask: Tensor | None = None, seeds: Sequence[int] | None = None) -> None:
        """Draw new scenes where `mask` ([B] bool) is set (everywhere by default; `seeds`:
        :meth:`World.reset`)."""
        mask = (
            torch.ones(self.batch, dtype=torch.bool, device=self.device) if mask is None else mask
        )
        count = int(mask.sum())
        if count == 0:
            return
        p, w = self.p, self.p.lane_width
        sample = lambda k, generator: sample_highway_scene(p, k, generator)  # noqa: E731
        scene = self._draw(sample, count, seeds).to(self.device)
        fresh = self.empty_state(count)
        cast = lambda t: t.to(self.dtype)  # noqa: E731
        fresh["lane"][:, 0] = scene["ego_lane"]
        fresh["lane"][:, 1:] = scene["lane"]
        fresh["x"][:, 0] = p.ego_start
        fresh["x"][:, 1:] = cast(scene["x"])
        fresh["y"] = cast(fresh["lane"] * w)
        fresh["speed"][:, 0] = cast(scene["ego_speed"])
        fresh["speed"][:, 1:] = cast(scene["speed"])
        fresh["target_lane"] = fresh["lane"].clone()
        index = self._speed_index(fresh["speed"][:, 0])
        fresh["speed_index"] = index
        fresh["target_speed"][:, 0] = self.target_speeds[index]
        fresh["target_speed"][:, 1:] = fresh["speed"][:, 1:]
        fresh["delta"][:, 1:] = cast(scene["delta"])
        fresh["timer"] = torch.remainder(
            (fresh["x"] + fresh["y"]) * torch.pi, MODEL.lane_change_delay
        )
        fresh["lane_changes"][:, 1:] = p.sv_model == "idm_mobil"
        fresh["task_lane"] = scene["target_lane"]
        self.state[mask] = fresh
        self.positions_changed()

    def positions_changed(self) -> None:
        """Forget the pairwise geometry of the old positions."""
        self._cache = None

    # --- neighbours, IDM, MOBIL ------------------------------------------------------------
    def _geometry(self) -> dict[str, Tensor]:
        """Where each vehicle stands along the road, computed once per simulation step: the
        vehicles sorted by x (``order`` [B, N], ``rank`` its inverse), and per lane, from each
        sorted position, the sorted position of the next vehicle on that lane at or after it
        (``next_on`` [B, lanes, N + 1], N: none) and of the last one before it (``last_before``
        [B, lanes, N], -1: none); on a lane means highway-env's margin."""
        if self._cache is None:
            s, w, n = self.state, self.p.lane_width, self.n
            order = s["x"].argsort(dim=-1, stable=True)
            positions = torch.arange(n, device=self.device).expand_as(order)
            rank = torch.empty_like(order).scatter_(1, order, positions)
            lanes = torch.arange(self.p.lanes, device=self.device, dtype=self.dtype) * w
            y = s["y"].gather(1, order)
            on_lane = (y[:, None, :] - lanes[None, :, None]).abs() <= w / 2 + NEIGHBOUR_MARGIN
            at = positions[:, None, :].expand_as(on_lane)
            ahead = torch.where(on_lane, at, n).flip(-1).cummin(-1).values.flip(-1)
            before = torch.where(on_lane, at, -1).cummax(-1).values
            self._cache = {
                "order": order,
                "rank": rank,
                "next_on": torch.nn.functional.pad(ahead, (0, 1), value=n),
                "last_before": torch.nn.functional.pad(before[..., :-1], (1, 0), value=-1),
            }
            self._cache["current"] = self._neighbours(s["lane"])
        return self._cache

    def _neighbours(
        self, lane: Tensor, b: Tensor | None = None, i: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Front and rear vehicle of each vehicle on `lane` [B, N] (index, -1 when none), as
        highway-env's ``Road.neighbour_vehicles`` on a straight lane: the nearest ahead (x at
        least its own) and behind (x below its own) among those on `lane`. Of vehicles at the
        very same x, the later in index order counts as ahead. With `b`, `i` (flat scene and
        vehicle indices) those vehicles' only, `lane` theirs."""
        g = self._cache if self._cache is not None else self._geometry()
        n, lanes = self.n, self.p.lanes
        if b is None:
            b, i = self._rows, self._columns
        rank = g["rank"].take(b * n + i)
        after = g["next_on"].take((b * lanes + lane) * (n + 1) + rank + 1)
        before = g["last_before"].take((b * lanes + lane) * n + rank)
        front = torch.where(after < n, g["order"].take(b * n + after.clamp(max=n - 1)), -1)
        rear = torch.where(before >= 0, g["order"].take(b * n + before.clamp(min=0)), -1)
        return front, rear

    def _current_neighbours(self) -> tuple[Tensor, Tensor]:
        """Neighbours on the current lanes, cached until the vehicles move."""
        return self._geometry()["current"]

    def _vehicles(self, index: Tensor | None = None, b: Tensor | None = None) -> dict[str, Tensor]:
        """The IDM inputs of the vehicles `index` [B, N] points at (None: each vehicle itself;
        -1: nobody), gathered once so that several IDM evaluations share them. With `b` (flat
        scene indices) `index` is flat too: the vehicles of those scenes."""
        s = self.state
        keys = ("x", "speed", "heading", "target_speed")
        if index is None:
            fields = {key: s[key] for key in keys}
            fields["exists"] = torch.ones_like(s["crashed"])
            return fields
        exists = index >= 0
        at = (self._rows if b is None else b) * self.n + index.clamp(min=0)
        fields = {key: s[key].take(at) * exists for key in keys}
        fields["exists"] = exists
        return fields

    def _accel(self, delta: Tensor, ego: dict[str, Tensor], front: dict[str, Tensor]) -> Tensor:
        """IDM acceleration of `ego` behind `front` (from :meth:`_vehicles`) with exponent
        `delta`: 0 where there is no ego, the free-road term where there is no front."""
        a = idm_acceleration(
            delta,
            ego["speed"],
            ego["target_speed"].clamp(0, self.p.speed_limit),
            front["x"] - ego["x"],
            front["speed"],
            front["heading"] - ego["heading"],
            front["exists"],
        )
        return torch.where(ego["exists"], a, torch.zeros_like(a))

    def _mobil(self, b: Tensor, i: Tensor, lane: Tensor, now: tuple[dict, dict, dict]) -> Tensor:
        """MOBIL's verdict for vehicles `i` of scenes `b` (flat) moving to `lane`; `now`: their
        IDM inputs, their front's and their rear's (:meth:`_vehicles`), which every lane asked
        about shares (highway-env's ``IDMVehicle.mobil``, no route: the acceleration-gain
        branch); every IDM call uses the deciding vehicle's parameters, as highway-env's do."""
        me, front_old, rear_old = now
        front_index, rear_index = self._neighbours(lane, b, i)
        front_new, rear_new = self._vehicles(front_index, b), self._vehicles(rear_index, b)
        delta = self.state["delta"][b, i]
        limit = -MODEL.lane_change_max_braking
        new_following_pred = self._accel(delta, rear_new, me)
        new_following = self._accel(delta, rear_new, front_new)
        self_pred = self._accel(delta, me, front_new)
        self_now = self._accel(delta, me, front_old)
        old_following = self._accel(delta, rear_old, me)
        old_following_pred = self._accel(delta, rear_old, front_old)
        gain = (
            self_pred
            - self_now
            + MODEL.politeness
            * (new_following_pred - new_following + old_following_pred - old_following)
        )
        return (new_following_pred >= limit) & (gain >= MODEL.lane_change_min_gain)

    # --- one simulation step -----------------------------------------------------------------
    def _act(self) -> tuple[Tensor, Tensor]:
        """Lane decisions, steering and accelerations of every vehicle (highway-env's act)."""
        s, p = self.state, self.p
        front_index, rear_index = self._current_neighbours()
        me, front = self._vehicles(), self._vehicles(front_index)
        sv = self._sv
        active = sv & ~s["crashed"]
        changing = s["lane"] != s["target_lane"]
        if self._work(active & changing):
            # an ongoing change is aborted if someone else heads for the same lane just ahead
            b, i, selected = self._where(active & changing)
            target = s["target_lane"][b, i][:, None]
            same_target = (s["target_lane"][b] == target) & (s["lane"][b] != target)
            d = s["x"][b] - s["x"][b, i][:, None]
            d_star = desired_gap(
                s["speed"][b, i][:, None],
                s["speed"][b],
                s["heading"][b] - s["heading"][b, i][:, None],
            )
            others = self._columns != i[:, None]
            conflict = same_target & others & (d > 0) & (d < d_star)
            abort = selected & conflict.any(-1)
            s["target_lane"][b, i] = torch.where(abort, s["lane"][b, i], target[:, 0])
        # MOBIL, every LANE_CHANGE_DELAY seconds, left then right (right wins)
        decide = active & ~changing & (s["timer"] > MODEL.lane_change_delay)
        s["timer"] = torch.where(decide, torch.zeros_like(s["timer"]), s["timer"])
        candidate = decide & s["lane_changes"] & (s["speed"].abs() >= 1)
        if self._work(candidate):
            b, i, selected = self._where(candidate)
            now = (
                self._vehicles(i, b),
                self._vehicles(front_index[b, i], b),
                self._vehicles(rear_index[b, i], b),
            )
            for step in (-1, 1):
                lane = s["lane"][b, i] + step
                valid = selected & (lane >= 0) & (lane < p.lanes)
                lane = lane.clamp(0, p.lanes - 1)
                ok = valid & self._mobil(b, i, lane, now)
                s["target_lane"][b, i] = torch.where(ok, lane, s["target_lane"][b, i])
        steering = self._steering(s["target_lane"])
        accel = self._accel(s["delta"], me, front)
        changing = s["lane"] != s["target_lane"]
        if self._work(changing):
            target_front = self._vehicles(self._neighbours(s["target_lane"])[0])
            accel = torch.where(
                changing, torch.minimum(accel, self._accel(s["delta"], me, target_front)), accel
            )
        accel = accel.clamp(-MODEL.acc_max, MODEL.acc_max)
        ego_accel = MODEL.kp_a * (s["target_speed"][:, 0] - s["speed"][:, 0])
        accel = torch.cat([ego_accel[:, None], accel[:, 1:]], dim=1)
        accel = torch.where(s["crashed"] & sv, s["accel"], accel)  # crashed SVs keep their action
        return self._controlled_ego(steering, accel)

    def _physics(self, steering: Tensor, accel: Tensor, dt: float) -> None:
        s = self.state
        steering, accel = clip_actions(s["speed"], steering, accel, s["crashed"])
        low, high = self.p.ego_accel_limits
        accel = torch.cat([accel[:, :1].clamp(low, high), accel[:, 1:]], dim=1)
        s["steering"], s["accel"] = steering, accel
        s["x"], s["y"], s["heading"], s["speed"] = bicycle_step(
            s["x"], s["y"], s["heading"], s["speed"], steering, accel, dt
        )
        self._apply_impacts()
        s["timer"] = s["timer"] + dt
        s["lane"] = torch.round(s["y"] / self.p.lane_width).clamp(0, self.p.lanes - 1).long()
        self.positions_changed()
        self._collide(dt)

    # --- decisions ---------------------------------------------------------------------------
    def _apply_meta_action(self, action: Tensor) -> None:
        s, p = self.state, self.p
        lane = s["target_lane"][:, 0]
        new = torch.where(action == LANE_LEFT, (lane - 1).clamp(min=0), lane)
        new = torch.where(action == LANE_RIGHT, (new + 1).clamp(max=p.lanes - 1), new)
        if p.ego_safe_lane_changes:
            new = torch.where(self._ego_change_is_safe(new), new, lane)
        s["target_lane"][:, 0] = new
        self._apply_speed_action(action)

    def _ego_change_is_safe(self, lane: Tensor) -> Tensor:
        """[B] MOBIL's safety criterion for the ego heading for `lane` [B]: its new follower
        there, with its own IDM, brakes no harder than b_safe behind it (``_mobil``'s test)."""
        scenes = self._rows[:, 0]
        ego = torch.zeros_like(scenes)
        rear_index = self._neighbours(lane, scenes, ego)[1]
        rear, me = self._vehicles(rear_index, scenes), self._vehicles(ego, scenes)
        delta = gather(self.state["delta"], rear_index[:, None])[:, 0]
        return self._accel(delta, rear, me) >= -MODEL.lane_change_max_braking

    def _simulation_step(self, dt: float) -> None:
        steering, accel = self._act()
        self._physics(steering, accel, dt)

    # --- what a lower level reads (bida.motion.scene.WorldScene) ----------------------------
    @staticmethod
    def lane_index(lane: Tensor | int) -> tuple[str, str, int]:
        """highway-env's index of lane number `lane`."""
        return ("0", "1", int(lane))

    def reference_lanes(self, index: int) -> tuple[list, bool]:
        """Scene `index`'s target lane, with lateral offsets (the scenario's)."""
        return [self.lane_index(self.state["target_lane"][index, 0])], True

    def road_edges(self, index: int) -> tuple[float, float]:
        """The carriageway's edges from the centre of scene `index`'s target lane."""
        lane = int(self.state["target_lane"][index, 0])
        return highway_edges(self.p.lanes, self.p.lane_width, lane)

    def _steering(self, target: Tensor) -> Tensor:
        """highway-env's ``steering_control`` towards the `target` lanes ``[B, N]``."""
        s = self.state
        lateral = s["y"] - target * self.p.lane_width
        return lane_keeping_steering(lateral, wrap_to_pi(s["heading"]), s["speed"])

    def _ego_relation(self) -> tuple[Tensor, Tensor]:
        """Nobody yields on the highway; followers: vehicles whose leader, in their lane or the
        lane they change to, is the ego."""
        s = self.state
        front, _ = self._current_neighbours()
        follows = front == 0
        changing = s["lane"] != s["target_lane"]
        if self._work(changing):
            target_front, _ = self._neighbours(s["target_lane"])
            follows |= changing & (target_front == 0)
        return torch.zeros_like(follows), follows

    def _manoeuvre_key(self) -> Tensor:
        return self.state["target_lane"][:, 0]

    def _ego_phase(self, task: EgoTask) -> Tensor:
        s = self.state
        return collision.lane_phase(s["lane"][:, 0] != s["target_lane"][:, 0])

    def _ego_task(self) -> EgoTask:
        s = self.state
        return highway_task(
            self.p, s["lane"][:, 0], s["y"][:, 0], s["heading"][:, 0], s["task_lane"]
        )

    # --- observation -------------------------------------------------------------------------
    def observe(self) -> Tensor:
        s, p = self.state, self.p
        task = self._ego_task()
        ego = torch.stack([s["x"][:, 0], s["y"][:, 0], s["heading"][:, 0], s["speed"][:, 0]], -1)
        rest = [s[key][:, 1:] for key in ("x", "y", "heading", "speed")]
        others = torch.stack([*rest, torch.zeros_like(rest[0])], -1)
        present = s["present"][:, 1:]
        return scenario_observation(p, ego, others, present, task.features, task.heading).to(
            torch.float32
        )


# --- the task, shared with the search's model ---------------------------------------------
def highway_offroad(p: HighwayConfig, y: Tensor, heading: Tensor) -> Tensor:
    """A corner of the ego's box beyond the carriageway (the box reaches this far across it)."""
    w = p.lane_width
    reach = MODEL.length / 2 * torch.sin(heading).abs() + MODEL.width / 2 * torch.cos(heading).abs()
    return (y - reach < -w / 2) | (y + reach > (p.lanes - 0.5) * w)


def highway_settled(
    p: HighwayConfig, lane: Tensor, y: Tensor, heading: Tensor, task_lane: Tensor
) -> Tensor:
    """Task complete: in the task lane, near its centre line and parallel to it."""
    lateral = y - task_lane * p.lane_width
    return (
        (lane == task_lane)
        & (lateral.abs() <= p.settle_lateral)
        & (wrap_to_pi(heading).abs() <= p.settle_heading)
    )


def highway_task_features(p: HighwayConfig, y: Tensor, task_lane: Tensor) -> Tensor:
    """Row 0's task features ``[..., 2]``: the signed distance to the task lane and the offset
    from the road's centre, both relative to the road width."""
    w, width = p.lane_width, p.lanes * p.lane_width
    centre = (p.lanes - 1) * w / 2
    return torch.stack([(task_lane * w - y) / width, (y - centre) / (width / 2)], -1)


def highway_task(
    p: HighwayConfig, lane: Tensor, y: Tensor, heading: Tensor, task_lane: Tensor
) -> EgoTask:
    """The ego's task on the highway (task features, relative heading, off-road, settled)."""
    return EgoTask(
        highway_task_features(p, y, task_lane),
        wrap_to_pi(heading),
        highway_offroad(p, y, heading),
        highway_settled(p, lane, y, heading, task_lane),
    )
