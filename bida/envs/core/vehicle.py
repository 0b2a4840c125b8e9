"""The constants of highway-env's vehicle models, read from its classes (never retyped): one
source for the scenarios' samplers, the batched worlds and the search."""

from __future__ import annotations

from dataclasses import dataclass

from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle


@dataclass(frozen=True)
class ModelConstants:
    """Constants of highway-env's vehicle classes (read, not retyped), taken when this module is
    imported, before any highway-env scenario can rewrite ``IDMVehicle``'s class attributes."""

    length: float = Vehicle.LENGTH
    width: float = Vehicle.WIDTH
    max_speed: float = Vehicle.MAX_SPEED
    min_speed: float = Vehicle.MIN_SPEED
    kp_a: float = ControlledVehicle.KP_A
    kp_heading: float = ControlledVehicle.KP_HEADING
    kp_lateral: float = ControlledVehicle.KP_LATERAL
    tau_pursuit: float = ControlledVehicle.TAU_PURSUIT
    max_steering: float = ControlledVehicle.MAX_STEERING_ANGLE
    acc_max: float = IDMVehicle.ACC_MAX
    comfort_acc_max: float = IDMVehicle.COMFORT_ACC_MAX
    comfort_acc_min: float = IDMVehicle.COMFORT_ACC_MIN
    distance_wanted: float = IDMVehicle.DISTANCE_WANTED
    time_wanted: float = IDMVehicle.TIME_WANTED
    politeness: float = IDMVehicle.POLITENESS
    lane_change_min_gain: float = IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN
    lane_change_max_braking: float = IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED
    lane_change_delay: float = IDMVehicle.LANE_CHANGE_DELAY
    delta: float = IDMVehicle.DELTA
    delta_range: tuple[float, float] = tuple(IDMVehicle.DELTA_RANGE)


MODEL = ModelConstants()


@dataclass(frozen=True)
class Deviations:
    """Where our road users deliberately differ from highway-env's, alike in both backends (each
    an artifact that counted as a collision or an invasive action; docs/scenarios.md,
    "Deviations from highway-env")."""

    steering_min_speed: float = 3.0
    """[m/s] the lane-keeping controller assumes at least this speed: highway-env divides by the
    speed, so at a standstill any lateral offset saturates the steering."""
    min_speed: float = 0.0
    """[m/s] speeds are floored here after each step: highway-env's IDM brakes on past a
    standstill (its ``MIN_SPEED`` is -40 m/s), so queued vehicles drove backwards."""
    pedestrian_braking: float = -IDMVehicle.COMFORT_ACC_MIN
    """[m/s^2] a pedestrian does not step onto the carriageway in front of a vehicle that could
    not stop before its path at this deceleration (IDM's comfortable braking)."""


DEVIATIONS = Deviations()
