"""Pedestrians on crosswalks: highway-env has none (HighwayEnv issue #53), so they live here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pygame
from highway_env.road.graphics import WorldSurface
from highway_env.vehicle.objects import RoadObject

from bida.envs.core.vehicle import DEVIATIONS

CROSSWALK_LANES_AHEAD = 2
"""Vehicles stop for a busy crosswalk on their current lane or the next this many lanes of
their route. With one, a vehicle turning into the side road saw the side road's crosswalk only
once on the short turn, too late to stop from the main road's speed, hit the pedestrian, and the
wreck slid on into an ego waiting in the side road (docs/results.md)."""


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
    repeated), so the batched world, which draws the same, replays a pedestrian exactly.
    A pedestrian does not take a step (:meth:`blockers_at`) towards a vehicle within touching
    distance, whatever its speed (a step away from one it takes: one that stood still as a car
    passed turned its near miss into a hit), nor from the kerb onto the carriageway in front of
    a vehicle heading its way that could not stop at ``DEVIATIONS.pedestrian_braking`` before
    reaching it."""

    LENGTH = 0.6
    WIDTH = 0.6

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
        self.held_by: list = []  # the vehicles that kept it from its last step
        heading = self._heading()
        super().__init__(road, crosswalk.point(along), heading, speed)
        self.check_collisions = False

    def _heading(self) -> float:
        d = self.crosswalk.direction * (1.0 if self.forward else -1.0)
        return float(np.arctan2(d[1], d[0]))

    @property
    def on_carriageway(self) -> bool:
        return self._on_carriageway(self.along)

    def _on_carriageway(self, along: float) -> bool:
        return self.crosswalk.road_from <= along <= self.crosswalk.road_to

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
        self.held_by = []
        if self.wait > 0.0:
            self.wait = max(0.0, self.wait - dt)
            self.speed = 0.0 if self.wait > 0.0 else self.walking_speed
            return
        along = self.along + (1.0 if self.forward else -1.0) * self.walking_speed * dt
        self.held_by = self.blockers_at(along)
        if self.held_by:
            self.speed = 0.0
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

    def blockers_at(self, along: float) -> list:
        """The vehicles that keep it from the step to `along` (see the class)."""
        position = self.crosswalk.point(along)
        entering = not self.on_carriageway and self._on_carriageway(along)
        found = []
        for vehicle in self.road.vehicles:
            offset = position - vehicle.position
            distance = float(np.linalg.norm(offset))
            now = float(np.linalg.norm(self.position - vehicle.position))
            reach = (vehicle.diagonal + self.diagonal) / 2
            stopping = vehicle.speed**2 / (2 * DEVIATIONS.pedestrian_braking) + reach
            closing = entering and float(offset @ vehicle.velocity) > 0 and distance < stopping
            if (distance < reach and distance < now) or closing:
                found.append(vehicle)
        return found

    def to_dict(self, origin_vehicle=None, observe_intentions=True) -> dict:
        d = super().to_dict(origin_vehicle, observe_intentions)
        d["vx"], d["vy"] = self.velocity
        return d


class PedestrianGraphics:
    """A pedestrian on highway-env's ``WorldSurface`` (which draws none): a red disc at its
    position in world coordinates, as wide as its box, or `MIN_RADIUS` pixels in radius where
    that is larger (so it shows at any zoom)."""

    COLOR = (220, 20, 60)
    OUTLINE = (60, 60, 60)
    MIN_RADIUS = 3
    """[px]"""

    @classmethod
    def display(cls, pedestrian: Pedestrian, surface: WorldSurface) -> None:
        if not surface.is_visible(pedestrian.position):
            return
        center = surface.vec2pix(pedestrian.position)
        radius = max(surface.pix(pedestrian.LENGTH / 2), cls.MIN_RADIUS)
        pygame.draw.circle(surface, cls.COLOR, center, radius)
        pygame.draw.circle(surface, cls.OUTLINE, center, radius, 1)
