"""Pedestrians on crosswalks: highway-env has none (HighwayEnv issue #53), so they live here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.objects import RoadObject


@dataclass(frozen=True)
class Crosswalk:
    """A straight walkway across a road: pedestrians walk from `start` to `end` and back.

    `road_from` / `road_to` are the distances along the walkway [m] where the carriageway
    begins and ends; outside them the pedestrian waits on the kerb.
    """

    name: str
    start: np.ndarray
    end: np.ndarray
    width: float
    road_from: float
    road_to: float

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def direction(self) -> np.ndarray:
        return (self.end - self.start) / self.length

    @property
    def center(self) -> np.ndarray:
        return (self.start + self.end) / 2

    def point(self, along: float) -> np.ndarray:
        return self.start + along * self.direction


class Pedestrian(RoadObject):
    """A walker that crosses its crosswalk, waits on the far kerb, and crosses back.

    The waits on the kerb are drawn when the scene is (`waits`, used in turn, the last one
    repeated), so the batched world, which draws the same, replays a pedestrian exactly."""

    LENGTH = 0.6
    WIDTH = 0.6
    STANDING_SPEED = 0.5  # [m/s] a pedestrian waits for a vehicle slower than this in its way

    def __init__(
        self,
        road,
        crosswalk: Crosswalk,
        along: float,
        speed: float,
        forward: bool,
        waits: list[float],
    ) -> None:
        self.crosswalk = crosswalk
        self.along = along
        self.walking_speed = speed
        self.forward = forward
        self.waits = list(waits)
        self.turns = 0
        self.wait = 0.0
        heading = self._heading()
        super().__init__(road, crosswalk.point(along), heading, speed)
        self.check_collisions = False

    def _heading(self) -> float:
        d = self.crosswalk.direction * (1.0 if self.forward else -1.0)
        return float(np.arctan2(d[1], d[0]))

    @property
    def on_carriageway(self) -> bool:
        return self.crosswalk.road_from <= self.along <= self.crosswalk.road_to

    def approaching(self, margin: float) -> bool:
        """On the carriageway, or within `margin` of it and walking towards it."""
        cw = self.crosswalk
        if self.on_carriageway:
            return True
        if self.speed == 0.0:
            return False
        if self.along < cw.road_from:
            return self.forward and cw.road_from - self.along <= margin
        return (not self.forward) and self.along - cw.road_to <= margin

    def step(self, dt: float) -> None:
        if self.wait > 0.0:
            self.wait = max(0.0, self.wait - dt)
            self.speed = 0.0 if self.wait > 0.0 else self.walking_speed
            return
        along = self.along + (1.0 if self.forward else -1.0) * self.walking_speed * dt
        if self._blocked_at(self.crosswalk.point(along)):
            self.speed = 0.0  # nobody walks into a car standing on the crosswalk
            return
        self.speed = self.walking_speed
        self.along = along
        if not 0.0 <= self.along <= self.crosswalk.length:
            self.along = float(np.clip(self.along, 0.0, self.crosswalk.length))
            self.forward = not self.forward
            self.wait = float(self.waits[min(self.turns, len(self.waits) - 1)])
            self.turns += 1
            self.speed = 0.0
        self.position = self.crosswalk.point(self.along)
        self.heading = self._heading()

    def _blocked_at(self, position: np.ndarray) -> bool:
        reach = self.diagonal
        for vehicle in self.road.vehicles:
            if vehicle.speed < self.STANDING_SPEED and (
                np.linalg.norm(vehicle.position - position) < (vehicle.diagonal + reach) / 2
            ):
                return True
        return False

    def to_dict(self, origin_vehicle=None, observe_intentions=True) -> dict:
        d = super().to_dict(origin_vehicle, observe_intentions)
        d["vx"], d["vy"] = self.velocity
        return d
