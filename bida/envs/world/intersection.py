"""The T-intersection as a batched torch world: ``B`` scenes stepped at once.

Same road (:class:`bida.envs.roads.TJunction`, its lanes as tensors), scene sampler
(:func:`bida.envs.spawn.sample_intersection_scene`), vehicle models, priority regulation,
pedestrians, observation, reward and metrics as
:class:`bida.envs.intersection.IntersectionScenario`. Vehicles drive highway-env's
``ControlledVehicle`` along their routes (curved lanes included); their lane is highway-env's
closest lane by position and heading; ``RegulatedRoad``'s rule (every half second: predict
everyone 3 s ahead at constant speed along their routes, and stop the lower-priority one of each
conflicting pair) and our crosswalk stops decide who yields. Vehicles that reach the end of their
route leave: their column is marked absent and parked far away.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.envs.core import collision
from bida.envs.core.config import IntersectionConfig
from bida.envs.core.observation import scenario_observation
from bida.envs.core.spawn import WAITS, sample_intersection_scene
from bida.envs.core.units import KMH
from bida.envs.scenarios.pedestrians import Pedestrian
from bida.envs.scenarios.roads import JunctionRoad, TJunction
from bida.envs.world.base import EgoTask, World
from bida.envs.world.lanes import ROUTE, LaneTable, route_index
from bida.envs.world.models import (
    MODEL,
    NEIGHBOUR_MARGIN,
    bicycle_step,
    clip_actions,
    idm_acceleration,
    lane_keeping_steering,
    steering_speed,
    stop_line_acceleration,
    wrap_to_pi,
)
from bida.envs.world.pedestrians import CrosswalkPedestrians
from bida.envs.world.regulation import PREDICTION_TIMES, PriorityRegulation

SLOWER, IDLE, FASTER = range(3)
PARKED = 1.0e4  # where departed vehicles wait [m]


class IntersectionWorld(PriorityRegulation, CrosswalkPedestrians, World):
    """``B`` T-intersection scenes; `step` takes one longitudinal meta-action per scene."""

    faster, slower = FASTER, SLOWER
    n_actions = 3

    p: IntersectionConfig

    def _setup(self) -> None:
        p, dtype = self.p, self.dtype
        self.junction = TJunction(
            p.lane_width, p.lane_width + p.corner_radius, p.arm_length, p.side_length
        )
        network = self.junction.network(p.speed_limit)
        self.lanes = LaneTable(network, dtype, self.device)
        ids = self.lanes.index
        long = lambda rows: torch.tensor(rows, dtype=torch.long, device=self.device)  # noqa: E731
        self.routes = long([[ids[lane] for lane in r] for r in self.junction.routes.values()])
        self.ego_route = long([ids[lane] for lane in self.junction.ego_route])
        nodes = sorted({node for lane in ids for node in lane[:2]})
        self.lane_from = long([nodes.index(lane[0]) for lane in ids])
        self.lane_to = long([nodes.index(lane[1]) for lane in ids])
        self.next_by_road = long([self._only_successor(network, lane) for lane in ids])
        self.crosswalks = self.junction.crosswalks(p.crosswalk_width, p.kerb_width)
        road = JunctionRoad(network=network)
        road.setup_crosswalks(self.crosswalks, p.pedestrian_approach_margin)
        self.network, self.crosswalk_stops = network, road.crosswalk_stops
        self._lane_indices = list(ids)
        stops = torch.full((len(ids), len(self.crosswalks)), float("nan"), dtype=dtype)
        for lane, entries in road.crosswalk_stops.items():
            for cw, stop in entries:
                stops[ids[lane], [c.name for c in self.crosswalks].index(cw.name)] = stop
        self.stops = stops.to(self.device)
        cw = torch.tensor(
            [[*c.start, *c.direction, c.length, c.road_from, c.road_to] for c in self.crosswalks],
            dtype=dtype,
            device=self.device,
        ).reshape(len(self.crosswalks), 7)
        self.cw_start, self.cw_dir = cw[:, :2], cw[:, 2:4]
        self.cw_length, self.cw_from, self.cw_to = cw[:, 4], cw[:, 5], cw[:, 6]
        self.walkers = len(self.crosswalks) * p.pedestrians_per_crosswalk
        self.times = torch.tensor(PREDICTION_TIMES, dtype=dtype, device=self.device)
        self._coords: tuple[Tensor, Tensor] | None = None
        self._fronts: list[tuple[Tensor, Tensor, tuple[Tensor, Tensor]]] = []

    def _only_successor(self, network, lane) -> int:
        """The lane highway-env's ``next_lane`` falls back to past a route's end: the one lane
        leaving the end node (the lane itself where there is none or several)."""
        after = [
            (lane[1], b, i)
            for b, ls in network.graph.get(lane[1], {}).items()
            for i, _ in enumerate(ls)
        ]
        return self.lanes.index[after[0] if len(after) == 1 else lane]

    # --- state -----------------------------------------------------------------------------
    def empty_state(self, batch: int | None = None) -> TensorDict:
        b = self.batch if batch is None else batch
        n, m, f, dev = self.n, self.walkers, self.dtype, self.device
        fields = self._common_state(b)
        fields.update(
            lane=torch.zeros(b, n, dtype=torch.long, device=dev),
            target_lane=torch.zeros(b, n, dtype=torch.long, device=dev),
            route=torch.zeros(b, n, ROUTE, dtype=torch.long, device=dev),
            route_pos=torch.zeros(b, n, dtype=torch.long, device=dev),
            yielding=torch.zeros(b, n, dtype=torch.bool, device=dev),
            yield_to=torch.full((b, n), -1, dtype=torch.long, device=dev),
            road_steps=torch.zeros(b, dtype=torch.long, device=dev),
            walk_crosswalk=torch.zeros(b, m, dtype=torch.long, device=dev),
            walk_hit=torch.zeros(b, m, dtype=torch.bool, device=dev),
            walk_held=torch.zeros(b, m, dtype=torch.bool, device=dev),
            walk_forward=torch.zeros(b, m, dtype=torch.bool, device=dev),
            walk_waits=torch.zeros(b, m, WAITS, dtype=f, device=dev),
            walk_turns=torch.zeros(b, m, dtype=torch.long, device=dev),
            **{
                f"walk_{key}": torch.zeros(b, m, dtype=f, device=dev)
                for key in ("along", "speed", "wait", "x", "y", "heading", "v")
            },
        )
        return self._state(fields, b)

    def reset(self, mask: Tensor | None = None, seeds: Sequence[int] | None = None) -> None:
        """Draw new scenes where `mask` ([B] bool) is set (everywhere by default; `seeds`:
        :meth:`World.reset`)."""
        if mask is None:
            mask = torch.ones(self.batch, dtype=torch.bool, device=self.device)
        count = int(mask.sum())
        if count == 0:
            return
        p, lanes = self.p, self.lanes
        sample = lambda k, generator: sample_intersection_scene(  # noqa: E731
            p, self.junction, k, generator
        )
        scene = self._draw(sample, count, seeds).to(self.device)
        fresh = self.empty_state(count)
        cast = lambda t: t.to(self.dtype)  # noqa: E731
        route = torch.cat([self.ego_route.expand(count, 1, ROUTE), self.routes[scene["route"]]], 1)
        s = torch.cat(
            [
                torch.full((count, 1), p.side_length - p.ego_start_distance, dtype=self.dtype),
                cast(scene["s"]),
            ],
            1,
        ).to(self.device)
        first = route[..., 0]
        fresh["route"] = route
        fresh["x"], fresh["y"], fresh["heading"] = lanes.pose(first, s)
        fresh["speed"][:, 0] = p.ego_speed_kmh * KMH
        fresh["speed"][:, 1:] = cast(scene["speed"])
        index = self._speed_index(fresh["speed"][:, 0])
        fresh["speed_index"] = index
        fresh["target_speed"][:, 0] = self.target_speeds[index]
        fresh["target_speed"][:, 1:] = cast(scene["desired"])
        fresh["delta"][:, 1:] = cast(scene["delta"])
        fresh["present"][:, 1:] = scene["present"]
        fresh["lane"] = lanes.closest(fresh["x"], fresh["y"], fresh["heading"])
        fresh["target_lane"] = fresh["lane"].clone()
        self.park(fresh, ~fresh["present"])
        walk = {key: scene[f"walk_{key}"] for key in ("crosswalk", "along", "speed", "forward")}
        fresh["walk_crosswalk"] = walk["crosswalk"]
        fresh["walk_along"] = cast(walk["along"])
        fresh["walk_speed"] = cast(walk["speed"])
        fresh["walk_v"] = cast(walk["speed"])
        fresh["walk_forward"] = walk["forward"]
        fresh["walk_waits"] = cast(scene["walk_waits"])
        self._place_walkers(fresh)
        self.state[mask] = fresh
        self.positions_changed()

    @staticmethod
    def park(state: TensorDict, gone: Tensor) -> None:
        for key, value in (("x", PARKED), ("y", PARKED), ("speed", 0.0), ("accel", 0.0)):
            state[key] = torch.where(gone, torch.full_like(state[key], value), state[key])
        state["steering"] = torch.where(
            gone, torch.zeros_like(state["steering"]), state["steering"]
        )

    # --- geometry ----------------------------------------------------------------------------
    def positions_changed(self) -> None:
        """Forget the lane coordinates and front vehicles of the old positions."""
        self._coords = None
        self._fronts = []

    def _coordinates(self) -> tuple[Tensor, Tensor]:
        """(s, r) ``[B, N, L]`` of every vehicle on every lane, computed once per position
        update (see :meth:`positions_changed`)."""
        if self._coords is None:
            s = self.state
            lanes = torch.arange(self.lanes.count, device=self.device)
            self._coords = self.lanes.local_coordinates(lanes, s["x"][..., None], s["y"][..., None])
        return self._coords

    def _on_lanes(self, lane: Tensor) -> tuple[Tensor, Tensor]:
        """(s, r) ``[B, i, j]``: vehicle j's coordinates on vehicle i's lane `lane` [B, N]."""
        index = lane[:, None, :].expand(-1, self.n, -1)
        along, across = (c.gather(2, index).transpose(1, 2) for c in self._coordinates())
        return along, across

    def _front(self, lane: Tensor) -> tuple[Tensor, Tensor]:
        """Each vehicle's front vehicle on `lane` [B, N] (index, -1 when none) and its
        coordinate there, as highway-env's ``Road.neighbour_vehicles``; on the CPU remembered
        until the vehicles move (the watch after a step and the next step ask the same)."""
        if self.device.type != "cpu":  # comparing would synchronise the device
            return self._find_front(lane)
        present = self.state["present"]
        for lanes, mask, found in self._fronts:
            if torch.equal(lanes, lane) and torch.equal(mask, present):
                return found
        found = self._find_front(lane)
        self._fronts.append((lane.clone(), present.clone(), found))
        return found

    def _find_front(self, lane: Tensor) -> tuple[Tensor, Tensor]:
        s = self.state
        along, across = self._on_lanes(lane)
        own = along.diagonal(dim1=1, dim2=2)
        on = self.lanes.on_lane(lane[:, :, None], along, across, NEIGHBOUR_MARGIN)
        on = on & s["present"][:, None] & ~self._eye & (along >= own[..., None])
        ahead, front = torch.where(on, along, torch.full_like(along, math.inf)).min(-1)
        return torch.where(ahead.isfinite(), front, -1), ahead

    def _lane_coordinates(self, lane: Tensor) -> tuple[Tensor, Tensor]:
        """(s, r) [B, N] of each vehicle on its own lane `lane` [B, N]."""
        along, across = (c.gather(2, lane[..., None]).squeeze(-1) for c in self._coordinates())
        return along, across

    # --- behaviour -----------------------------------------------------------------------------
    def _follow_road(self, acting: Tensor) -> None:
        """highway-env's ``follow_road`` + ``next_lane``: past the end of the target lane, drop
        it from the route and take the route's next lane (or the road's only successor)."""
        s, lanes = self.state, self.lanes
        target, pos, route = s["target_lane"], s["route_pos"], s["route"]
        along, _ = self._lane_coordinates(target)
        after = acting & lanes.after_end(target, along)
        head = route.gather(-1, pos.clamp(max=ROUTE - 1)[..., None]).squeeze(-1)
        pos = pos + (after & (pos < ROUTE) & (head == target)).long()
        head = route.gather(-1, pos.clamp(max=ROUTE - 1)[..., None]).squeeze(-1)
        follows = (pos < ROUTE) & (self.lane_from[head] == self.lane_to[target])
        s["route_pos"] = pos
        s["target_lane"] = torch.where(
            after, torch.where(follows, head, self.next_by_road[target]), target
        )

    def _steering(self, target: Tensor) -> Tensor:
        """highway-env's ``steering_control`` towards the `target` lanes ``[B, N]``, curved
        lanes included."""
        s, lanes = self.state, self.lanes
        along, lateral = self._lane_coordinates(target)
        ahead = along + steering_speed(s["speed"]) * MODEL.tau_pursuit
        heading_error = wrap_to_pi(s["heading"] - lanes.heading_at(target, ahead))
        return lane_keeping_steering(lateral, heading_error, s["speed"])

    def _idm(self, front: Tensor, along: Tensor) -> Tensor:
        """IDM towards `front` [B, N] at coordinate `along` on each vehicle's current lane
        (highway-env measures every gap on the current lane)."""
        s = self.state
        own, _ = self._lane_coordinates(s["lane"])
        gather = lambda key: s[key].gather(-1, front.clamp(min=0))  # noqa: E731
        return idm_acceleration(
            s["delta"],
            s["speed"],
            s["target_speed"].clamp(min=0).minimum(self.lanes.speed_limit[s["lane"]]),
            along - own,
            gather("speed"),
            gather("heading") - s["heading"],
            front >= 0,
        )

    def _gap_on_current_lane(self, front: Tensor) -> Tensor:
        s = self.state
        along, _ = self._on_lanes(s["lane"])
        return along.gather(-1, front.clamp(min=0)[..., None]).squeeze(-1)

    def _act(self) -> tuple[Tensor, Tensor]:
        """Steering and acceleration of every vehicle (highway-env's ``act``)."""
        s = self.state
        acting = s["present"] & (~s["crashed"] | ~self._sv)
        self._follow_road(acting)
        steering = self._steering(s["target_lane"])
        front, along = self._front(s["lane"])
        accel = self._idm(front, along)
        changing = s["lane"] != s["target_lane"]
        if self._work(changing):
            target_front, _ = self._front(s["target_lane"])
            target_accel = self._idm(target_front, self._gap_on_current_lane(target_front))
            accel = torch.where(changing, torch.minimum(accel, target_accel), accel)
        accel = accel.clamp(-MODEL.acc_max, MODEL.acc_max)
        distance, stop = self._crosswalk_stop()
        if self._work(stop):
            none = torch.full_like(front, -1)
            free = self._idm(none, torch.zeros_like(distance))
            brake = stop_line_acceleration(free, s["speed"], distance)
            accel = torch.where(
                stop, torch.minimum(accel, brake).clamp(-MODEL.acc_max, MODEL.acc_max), accel
            )
        ego_accel = MODEL.kp_a * (s["target_speed"][:, 0] - s["speed"][:, 0])
        if self.p.ego_crosswalk_stops:  # free-road term: the controller's, within its top
            free = ego_accel.clamp(max=self.p.ego_accel_limits[1])
            brake = stop_line_acceleration(free, s["speed"][:, 0], distance[:, 0])
            ego_accel = torch.where(stop[:, 0], torch.minimum(ego_accel, brake), ego_accel)
        accel = torch.cat([ego_accel[:, None], accel[:, 1:]], dim=1)
        accel = torch.where(s["crashed"] & self._sv, s["accel"], accel)
        steering = torch.where(s["crashed"] & self._sv, s["steering"], steering)
        return self._controlled_ego(steering, accel)

    # --- what a lower level reads (bida.motion.scene.WorldScene) ----------------------------
    def lane_index(self, lane: Tensor | int) -> tuple[str, str, int]:
        """highway-env's index of lane number `lane`."""
        return self._lane_indices[int(lane)]

    def reference_lanes(self, index: int) -> tuple[list, bool]:
        """The ego's route through the junction, without lateral offsets (the scenario's)."""
        return list(self.junction.ego_route), False

    def road_edges(self, index: int) -> None:
        """No one straight carriageway: the planner tests no road edges at the T."""
        return None

    def _simulation_step(self, dt: float) -> None:
        s, p = self.state, self.p
        steering, accel = self._act()
        s["road_steps"] = s["road_steps"] + 1
        period = int(p.simulation_frequency / JunctionRoad.REGULATION_FREQUENCY)
        regulate = s["road_steps"] % period == 0
        if self._work(regulate):
            before = s.select("target_speed", "yielding", "yield_to").clone()
            self._regulate()
            for key in ("target_speed", "yielding", "yield_to"):
                s[key] = torch.where(regulate[:, None], s[key], before[key])
        steering, accel = clip_actions(s["speed"], steering, accel, s["crashed"])
        low, high = p.ego_accel_limits
        accel = torch.cat([accel[:, :1].clamp(low, high), accel[:, 1:]], dim=1)
        gone = ~s["present"]
        s["steering"] = torch.where(gone, 0.0, steering)
        s["accel"] = torch.where(gone, 0.0, accel)
        s["x"], s["y"], s["heading"], s["speed"] = bicycle_step(
            s["x"], s["y"], s["heading"], s["speed"], s["steering"], s["accel"], dt
        )
        self._apply_impacts()
        self.positions_changed()
        s["lane"] = self.lanes.closest_from(*self._coordinates(), s["heading"])
        self._collide(dt)
        self._walk(dt)
        vehicles, walkers = self._walker_contact()
        s["crashed"] = s["crashed"] | vehicles
        s["walk_hit"] = s["walk_hit"] | walkers
        self._remove_departed()

    def _remove_departed(self) -> None:
        """Vehicles at the end of their route leave the scene, checked at every simulation step
        (as the scenario's): checked once per decision, a vehicle could pass the end and turn
        onto the road's only successor, a U-turn."""
        s, lanes = self.state, self.lanes
        along, _ = self._lane_coordinates(s["lane"])
        done = (s["lane"] == s["route"][..., -1]) & (
            along >= lanes.length[s["lane"]] - MODEL.length
        )
        gone = done & s["present"] & self._sv
        if self._work(gone):
            s["present"] = s["present"] & ~gone
            self.park(s, gone)
            self.positions_changed()

    # --- task ----------------------------------------------------------------------------------
    def _ego_relation(self) -> tuple[Tensor, Tensor]:
        s = self.state
        front, _ = self._front(s["lane"])
        target_front, _ = self._front(s["target_lane"])
        return s["yielding"] & (s["yield_to"] == 0), (front == 0) | (target_front == 0)

    def _route_index(self) -> Tensor:
        """The ego's lane along its route ``[B]``: 0 the side road (or off the route), 1 the
        turn, 2 the exit."""
        return route_index(self.ego_route, self.state["lane"][:, 0])

    def _manoeuvre_key(self) -> Tensor:
        return self._route_index()

    def _held_walkers(self) -> Tensor:
        return self.state["walk_held"]

    def _lane_priority(self) -> Tensor:
        return self.lanes.priority[self.state["lane"]]

    def _walker_role(self, walker: Tensor) -> Tensor:
        if self.walkers == 0:
            return torch.zeros_like(walker)
        crosswalk = self.state["walk_crosswalk"].gather(1, walker[:, None])[:, 0]
        return collision.PEDESTRIAN_ROLE + crosswalk

    def _ego_phase(self, task: EgoTask) -> Tensor:
        to_mouth = task.features[:, 1] * self.p.sensing_range
        return collision.junction_phase(self._route_index(), to_mouth, self.p.at_line_distance)

    def _ego_task(self) -> EgoTask:
        s = self.state
        return route_task(
            self.p,
            self.lanes,
            self.ego_route,
            s["lane"][:, 0],
            s["x"][:, 0],
            s["y"][:, 0],
            s["heading"][:, 0],
        )

    def _other_boxes(self) -> tuple[Tensor, Tensor, Tensor]:
        s = self.state
        boxes, sizes, present = super()._other_boxes()
        walkers = torch.stack([s["walk_x"], s["walk_y"], s["walk_heading"]], -1)
        size = torch.tensor(
            [Pedestrian.LENGTH, Pedestrian.WIDTH], dtype=self.dtype, device=self.device
        )
        return (
            torch.cat([boxes, walkers], 1),
            torch.cat([sizes, size.expand(self.batch, self.walkers, 2)], 1),
            torch.cat([present, torch.ones_like(s["walk_hit"])], 1),
        )

    def observe(self) -> Tensor:
        s, p = self.state, self.p
        task = self._ego_task()
        ego = torch.stack([s["x"][:, 0], s["y"][:, 0], s["heading"][:, 0], s["speed"][:, 0]], -1)
        vehicles = [s[key][:, 1:] for key in ("x", "y", "heading", "speed")]
        walkers = [s[f"walk_{key}"] for key in ("x", "y", "heading", "v")]
        others = torch.cat(
            [
                torch.stack([*vehicles, torch.zeros_like(vehicles[0])], -1),
                torch.stack([*walkers, torch.ones_like(walkers[0])], -1),
            ],
            1,
        )
        present = torch.cat([s["present"][:, 1:], torch.ones_like(s["walk_hit"])], 1)
        return scenario_observation(p, ego, others, present, task.features, task.heading).to(
            torch.float32
        )


# --- the ego's task, shared with the search's model --------------------------------------
def route_task(
    p: IntersectionConfig,
    lanes: LaneTable,
    route: Tensor,
    lane: Tensor,
    x: Tensor,
    y: Tensor,
    heading: Tensor,
) -> EgoTask:
    """The ego at (x, y, heading) on `lane` along its `route` (lane ids): the remaining route
    to the exit point and the signed distance to the junction mouth, both over the sensing range
    (as the scenario's ``task_features``); off-road; the task complete (``exit_distance`` into
    the route's last lane)."""
    along, lateral = lanes.local_coordinates(lane, x, y)
    k = route_index(route, lane)
    before = torch.cat([torch.zeros_like(lanes.length[:1]), lanes.length[route].cumsum(0)])
    route_s, _ = lanes.local_coordinates(route[k], x, y)
    travelled = before[k] + route_s
    exit_at = before[route.numel() - 1] + p.exit_distance
    mouth = before[1]  # the side road's length
    features = torch.stack([exit_at - travelled, mouth - travelled], -1) / p.sensing_range
    return EgoTask(
        features,
        wrap_to_pi(heading - lanes.heading_at(lane, along)),
        ~lanes.on_lane(lane, along, lateral),
        (lane == route[-1]) & (along >= p.exit_distance),
    )
