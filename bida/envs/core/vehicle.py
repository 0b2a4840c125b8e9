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
