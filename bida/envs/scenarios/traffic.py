"""The vehicles of our scenarios, built on highway-env's models.

highway-env's ``IntersectionEnv._make_vehicles`` rewrites ``IDMVehicle`` *class* attributes, so
every scenario that ran before could change our traffic. :class:`SurroundingVehicle` takes its own
copy of the IDM / MOBIL parameters from highway-env when this module is imported. Every vehicle
here carries the :class:`~bida.envs.core.vehicle.Deviations` from highway-env (the batched worlds
have the same), through :class:`Amended`.
"""

from __future__ import annotations

import functools
import math
from typing import Protocol

import numpy as np
from highway_env.envs.common.action import DiscreteMetaAction
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import MDPVehicle

from bida.envs.core.vehicle import DEVIATIONS, MODEL

IDM_PARAMETERS = (
    "ACC_MAX",
    "COMFORT_ACC_MAX",
    "COMFORT_ACC_MIN",
    "DISTANCE_WANTED",
    "TIME_WANTED",
    "DELTA",
    "DELTA_RANGE",
    "POLITENESS",
    "LANE_CHANGE_MIN_ACC_GAIN",
    "LANE_CHANGE_MAX_BRAKING_IMPOSED",
    "LANE_CHANGE_DELAY",
)


def stop_line_acceleration(free: float, speed: float, distance: float, length: float) -> float:
    """IDM towards a stop line `distance` metres ahead of a vehicle's centre (of `length`, at
    `speed`), as if a vehicle stood just beyond it, so that the front bumper stops short of the
    line: the free-road acceleration `free` less IDM's interaction term with a standing leader
    (the worlds' ``stop_line_acceleration``)."""
    ab = -MODEL.comfort_acc_max * MODEL.comfort_acc_min
    standing = MODEL.distance_wanted + speed * MODEL.time_wanted + speed**2 / (2 * math.sqrt(ab))
    gap = max(distance + length, 1e-2)
    return free - MODEL.comfort_acc_max * (standing / gap) ** 2


class Amended:
    """highway-env's vehicle with our deviations: the lane-keeping controller at no less than
    ``steering_min_speed``, and no speed below ``min_speed`` after a step."""

    speed: float

    def steering_control(self, target_lane_index) -> float:
        speed = self.speed
        self.speed = max(speed, DEVIATIONS.steering_min_speed)
        try:
            return super().steering_control(target_lane_index)  # type: ignore[misc]
        finally:
            self.speed = speed

    def step(self, dt: float) -> None:
        super().step(dt)  # type: ignore[misc]
        self.speed = max(self.speed, DEVIATIONS.min_speed)


class SurroundingVehicle(Amended, IDMVehicle):
    """highway-env's IDM + MOBIL vehicle with its parameters frozen at import time."""

    def idm_acceleration_to_stop(self, distance: float) -> float:
        """IDM acceleration towards a stop line `distance` metres ahead of the vehicle's centre,
        as if a vehicle stood just beyond it (so the front bumper stops short of the line)."""
        return stop_line_acceleration(
            self.acceleration(self, None), self.speed, distance, self.LENGTH
        )


for _name in IDM_PARAMETERS:
    setattr(SurroundingVehicle, _name, getattr(IDMVehicle, _name))


class YieldingVehicle(SurroundingVehicle):
    """An IDM vehicle that also stops for pedestrians on the crosswalks of its route."""

    def act(self, action: dict | str | None = None) -> None:
        super().act(action)
        if self.crashed:
            return
        distance = self.road.distance_to_occupied_crosswalk(self)
        if distance is not None:
            stop = self.idm_acceleration_to_stop(distance)
            self.action["acceleration"] = float(
                np.clip(min(self.action["acceleration"], stop), -self.ACC_MAX, self.ACC_MAX)
            )


class EgoController(Protocol):
    """Drives an :class:`EgoVehicle` with continuous controls (a lower level, e.g. planner + MPC).

    ``decide`` is called when a meta-action has set the ego's target lane and speed;
    ``control`` at every simulation step returns (acceleration [m/s^2], steering [rad])."""

    def decide(self, ego: EgoVehicle) -> None: ...

    def control(self, ego: EgoVehicle) -> tuple[float, float]: ...


class EgoVehicle(Amended, MDPVehicle):
    """highway-env's meta-action vehicle with acceleration limited to `accel_limits` [m/s^2].

    With a `controller` attached, meta-actions only set the target lane and speed (highway-env's
    bookkeeping), and the controller's (acceleration, steering) replaces highway-env's
    low-level controllers at every simulation step."""

    def __init__(self, *args, accel_limits: tuple[float, float] = (-6.0, 3.0), **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.accel_limits = accel_limits
        self.controller: EgoController | None = None

    crosswalk_stops = False
    """brake for the nearest busy crosswalk ahead (``ego_crosswalk_stops``; the road must be a
    ``JunctionRoad``) while no controller is attached"""

    def act(self, action: dict | str | None = None) -> None:
        if self.controller is None:
            super().act(action)
            if self.crosswalk_stops and not self.crashed:
                self._stop_for_crosswalks()
        elif action is not None:
            super().act(action)
            self.controller.decide(self)
        else:
            self.follow_road()
            acceleration, steering = self.controller.control(self)
            self.action = {"acceleration": float(acceleration), "steering": float(steering)}

    def _stop_for_crosswalks(self) -> None:
        """The speed controller's acceleration lowered for the stop line of the nearest busy
        crosswalk on its route, as :class:`YieldingVehicle`'s, its free-road term the
        controller's within the ego's top acceleration (``clip_actions`` then holds the result
        within the ego's limits)."""
        distance = self.road.distance_to_occupied_crosswalk(self)
        if distance is not None:
            accel = self.action["acceleration"]
            free = min(accel, self.accel_limits[1])
            stop = stop_line_acceleration(free, self.speed, distance, self.LENGTH)
            self.action["acceleration"] = float(min(accel, stop))

    def clip_actions(self) -> None:
        super().clip_actions()
        low, high = self.accel_limits
        self.action["acceleration"] = float(np.clip(self.action["acceleration"], low, high))


class MetaActions(DiscreteMetaAction):
    """highway-env's discrete meta-actions, driving an :class:`EgoVehicle`."""

    def __init__(self, env, accel_limits: tuple[float, float], **kwargs) -> None:
        super().__init__(env, **kwargs)
        self.accel_limits = accel_limits

    @property
    def vehicle_class(self):
        return functools.partial(
            EgoVehicle, target_speeds=self.target_speeds, accel_limits=self.accel_limits
        )
