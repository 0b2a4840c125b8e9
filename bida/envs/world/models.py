"""highway-env's vehicle models, vectorised over ``[B, N]`` tensors.

The same equations as ``highway_env.vehicle`` (kinematic bicycle with beta = atan(tan(delta)/2),
the lane-keeping steering controller, IDM, MOBIL), with their constants read from highway-env's
classes, so the batched world and the reference simulator agree to numerical precision while no
discrete decision flips.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from torch import Tensor

from bida.envs.traffic import SurroundingVehicle


@dataclass(frozen=True)
class ModelConstants:
    """Constants of highway-env's vehicle classes (read, not retyped)."""

    length: float = Vehicle.LENGTH
    width: float = Vehicle.WIDTH
    max_speed: float = Vehicle.MAX_SPEED
    min_speed: float = Vehicle.MIN_SPEED
    kp_a: float = ControlledVehicle.KP_A
    kp_heading: float = ControlledVehicle.KP_HEADING
    kp_lateral: float = ControlledVehicle.KP_LATERAL
    max_steering: float = ControlledVehicle.MAX_STEERING_ANGLE
    acc_max: float = SurroundingVehicle.ACC_MAX
    comfort_acc_max: float = SurroundingVehicle.COMFORT_ACC_MAX
    comfort_acc_min: float = SurroundingVehicle.COMFORT_ACC_MIN
    distance_wanted: float = SurroundingVehicle.DISTANCE_WANTED
    time_wanted: float = SurroundingVehicle.TIME_WANTED
    politeness: float = SurroundingVehicle.POLITENESS
    lane_change_min_gain: float = SurroundingVehicle.LANE_CHANGE_MIN_ACC_GAIN
    lane_change_max_braking: float = SurroundingVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED
    lane_change_delay: float = SurroundingVehicle.LANE_CHANGE_DELAY
    delta_range: tuple[float, float] = tuple(SurroundingVehicle.DELTA_RANGE)


MODEL = ModelConstants()


def not_zero(x: Tensor, eps: float = 1e-2) -> Tensor:
    """highway-env's ``utils.not_zero``: keep |x| >= eps, with x's sign (0 -> +eps)."""
    return torch.where(x.abs() > eps, x, torch.where(x >= 0, torch.full_like(x, eps), -eps))


def wrap_to_pi(x: Tensor) -> Tensor:
    return torch.remainder(x + math.pi, 2 * math.pi) - math.pi


def gather(values: Tensor, index: Tensor) -> Tensor:
    """``values[b, index[b, i]]`` for ``[B, N]`` values and ``[B, M]`` indices (-1 reads 0)."""
    return values.gather(-1, index.clamp(min=0)) * (index >= 0)


def desired_gap(v_ego: Tensor, v_front: Tensor, relative_heading: Tensor) -> Tensor:
    """IDM's desired distance d* (projected relative velocity, as highway-env)."""
    ab = -MODEL.comfort_acc_max * MODEL.comfort_acc_min
    dv = v_ego - v_front * torch.cos(relative_heading)
    return MODEL.distance_wanted + v_ego * MODEL.time_wanted + v_ego * dv / (2 * math.sqrt(ab))


def idm_acceleration(
    delta: Tensor,
    v_ego: Tensor,
    v0_ego: Tensor,
    gap: Tensor,
    v_front: Tensor,
    relative_heading: Tensor,
    has_front: Tensor,
) -> Tensor:
    """IDM acceleration; `gap` is the front's longitudinal distance along the lane [m]."""
    free = MODEL.comfort_acc_max * (
        1 - torch.pow(v_ego.clamp(min=0) / not_zero(v0_ego).abs(), delta)
    )
    interaction = MODEL.comfort_acc_max * torch.pow(
        desired_gap(v_ego, v_front, relative_heading) / not_zero(gap), 2
    )
    return free - torch.where(has_front, interaction, torch.zeros_like(interaction))


def lane_keeping_steering(lateral: Tensor, heading_error: Tensor, speed: Tensor) -> Tensor:
    """highway-env's ``steering_control`` on a straight lane: `lateral` offset from the target
    lane's centre, `heading_error` = heading - lane heading."""
    lateral_speed = -MODEL.kp_lateral * lateral
    heading_command = torch.arcsin((lateral_speed / not_zero(speed)).clamp(-1, 1))
    heading_ref = heading_command.clamp(-math.pi / 4, math.pi / 4)
    heading_rate = MODEL.kp_heading * wrap_to_pi(heading_ref - heading_error)
    slip = torch.arcsin((MODEL.length / 2 / not_zero(speed) * heading_rate).clamp(-1, 1))
    steering = torch.atan(2 * torch.tan(slip))
    return steering.clamp(-MODEL.max_steering, MODEL.max_steering)


def bicycle_step(
    x: Tensor, y: Tensor, heading: Tensor, speed: Tensor, steering: Tensor, accel: Tensor, dt: float
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """One Euler step of highway-env's kinematic bicycle (``Vehicle.step``)."""
    beta = torch.atan(0.5 * torch.tan(steering))
    x = x + speed * torch.cos(heading + beta) * dt
    y = y + speed * torch.sin(heading + beta) * dt
    heading = heading + speed * torch.sin(beta) / (MODEL.length / 2) * dt
    return x, y, heading, speed + accel * dt


def clip_actions(speed: Tensor, steering: Tensor, accel: Tensor, crashed: Tensor):
    """highway-env's ``Vehicle.clip_actions``: crashed vehicles brake to a stop, speed limits."""
    steering = torch.where(crashed, torch.zeros_like(steering), steering)
    accel = torch.where(crashed, -speed, accel)
    accel = torch.where(
        speed > MODEL.max_speed, torch.minimum(accel, MODEL.max_speed - speed), accel
    )
    accel = torch.where(
        speed < MODEL.min_speed, torch.maximum(accel, MODEL.min_speed - speed), accel
    )
    return steering, accel


def box_corners(x: Tensor, y: Tensor, heading: Tensor, length: float, width: float) -> Tensor:
    """Corners ``[..., 4, 2]`` of each road user's rectangle."""
    local = torch.tensor(
        [[-1, -1], [-1, 1], [1, 1], [1, -1]], dtype=x.dtype, device=x.device
    ) * torch.tensor([length / 2, width / 2], dtype=x.dtype, device=x.device)
    c, s = torch.cos(heading)[..., None], torch.sin(heading)[..., None]
    px = x[..., None] + c * local[:, 0] - s * local[:, 1]
    py = y[..., None] + s * local[:, 0] + c * local[:, 1]
    return torch.stack([px, py], dim=-1)


def rectangles_overlap(
    xi: Tensor,
    yi: Tensor,
    hi: Tensor,
    xj: Tensor,
    yj: Tensor,
    hj: Tensor,
    length: float,
    width: float,
) -> Tensor:
    """Whether rectangles i and j (equal ``length x width``) overlap, elementwise over
    broadcastable tensors: the separating-axis test on the four edge normals, with strict
    separation as highway-env's polygon test."""
    dx, dy = xj - xi, yj - yi
    rel = hj - hi
    c, s = torch.cos(rel).abs(), torch.sin(rel).abs()
    reach_u = length / 2 + length / 2 * c + width / 2 * s  # along a length axis
    reach_v = width / 2 + length / 2 * s + width / 2 * c  # along a width axis
    separated = torch.zeros_like(dx, dtype=torch.bool)
    for h in (hi, hj):
        cos_h, sin_h = torch.cos(h), torch.sin(h)
        separated = separated | ((dx * cos_h + dy * sin_h).abs() > reach_u)
        separated = separated | ((-dx * sin_h + dy * cos_h).abs() > reach_v)
    return ~separated
