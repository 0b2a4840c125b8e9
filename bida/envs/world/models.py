"""highway-env's vehicle models, vectorised over ``[B, N]`` tensors.

The same equations as ``highway_env.vehicle`` (kinematic bicycle with beta = atan(tan(delta)/2),
the lane-keeping steering controller, IDM, MOBIL), with their constants read from highway-env's
classes and our ``DEVIATIONS`` (which the highway-env side shares), so the batched world and the
reference simulator agree to numerical precision while no discrete decision flips.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from bida.envs.core.vehicle import DEVIATIONS, MODEL

NEIGHBOUR_MARGIN = 1.0  # highway-env's Road.neighbour_vehicles: on a lane within width/2 + this [m]


def not_zero(x: Tensor, eps: float = 1e-2) -> Tensor:
    """highway-env's ``utils.not_zero``: keep |x| >= eps, with x's sign (0 -> +eps)."""
    return torch.where(x >= 0, x.clamp(min=eps), x.clamp(max=-eps))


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


def idm_free_acceleration(delta: Tensor | float, v_ego: Tensor, v0_ego: Tensor) -> Tensor:
    """IDM's free-road term (no vehicle in front), at desired speed `v0_ego`."""
    return MODEL.comfort_acc_max * (
        1 - torch.pow(v_ego.clamp(min=0) / not_zero(v0_ego).abs(), delta)
    )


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
    return idm_free_acceleration(delta, v_ego, v0_ego) - idm_interaction(
        v_ego, gap, v_front, relative_heading, has_front
    )


def idm_interaction(
    v_ego: Tensor, gap: Tensor, v_front: Tensor, relative_heading: Tensor, has_front: Tensor
) -> Tensor:
    """IDM's interaction term (what the front costs), 0 where there is none."""
    interaction = MODEL.comfort_acc_max * torch.pow(
        desired_gap(v_ego, v_front, relative_heading) / not_zero(gap), 2
    )
    return torch.where(has_front, interaction, torch.zeros_like(interaction))


def new_follower_acceleration(
    others: tuple[Tensor, Tensor, Tensor, Tensor],
    present: Tensor,
    ego: tuple[Tensor, Tensor, Tensor],
    lane_y: Tensor,
    half_width: float,
) -> Tensor:
    """MOBIL's safety test for a lane change (highway-env's ``IDMVehicle.mobil``): the IDM
    acceleration ``[...]`` of the nearest of the vehicles (x, y, heading, speed ``[..., M]``)
    behind the ego (x, heading, speed ``[...]``) on the lane centred at `lane_y` ``[...]`` (on
    it as in ``Road.neighbour_vehicles``), with the ego its leader; +inf where nobody follows.
    Its desired speed (hidden in the world) is taken as its speed."""
    x, y, heading, speed = others
    ego_x, ego_heading, ego_speed = ego
    on_lane = present & ((y - lane_y[..., None]).abs() <= half_width + NEIGHBOUR_MARGIN)
    behind = ego_x[..., None] - x
    gap = torch.where(on_lane & (behind >= 0), behind, torch.full_like(x, math.inf))
    nearest, follower = gap.min(-1, keepdim=True)
    v = speed.gather(-1, follower)
    accel = idm_acceleration(
        MODEL.delta,
        v,
        v,
        nearest,
        ego_speed[..., None],
        ego_heading[..., None] - heading.gather(-1, follower),
        nearest.isfinite(),
    )[..., 0]
    return torch.where(nearest[..., 0].isfinite(), accel, torch.full_like(accel, math.inf))


def stop_line_acceleration(free: Tensor, speed: Tensor, distance: Tensor) -> Tensor:
    """IDM towards a stop line `distance` ahead (``JunctionRoad``'s crosswalk stops: a standing
    vehicle's rear there): the free-road acceleration `free` less the interaction term."""
    ab = -MODEL.comfort_acc_max * MODEL.comfort_acc_min
    standing = (
        MODEL.distance_wanted + speed * MODEL.time_wanted + speed * speed / (2 * math.sqrt(ab))
    )
    gap = (distance + MODEL.length).clamp(min=1e-2)
    return free - MODEL.comfort_acc_max * (standing / gap) ** 2


def speed_index(target_speeds: Tensor, speed: Tensor) -> Tensor:
    """highway-env's ``MDPVehicle.speed_to_index``: the nearest of the ego's target speeds."""
    top = target_speeds.numel() - 1
    x = (speed - target_speeds[0]) / (target_speeds[-1] - target_speeds[0])
    return torch.round(x * top).clamp(0, top).long()


def next_target_speed(
    target_speeds: Tensor,
    speed: Tensor,
    index: Tensor,
    target: Tensor,
    faster: Tensor,
    slower: Tensor,
) -> tuple[Tensor, Tensor]:
    """FASTER / SLOWER (``MDPVehicle``): the target speed one up / down from the one nearest
    the current speed; otherwise (index, target) unchanged."""
    nearest = speed_index(target_speeds, speed)
    moved = torch.where(faster, nearest + 1, nearest - 1).clamp(0, target_speeds.numel() - 1)
    changed = faster | slower
    index = torch.where(changed, moved, index)
    return index, torch.where(changed, target_speeds[index], target)


def steering_speed(speed: Tensor) -> Tensor:
    """The speed the lane-keeping controller assumes (``DEVIATIONS.steering_min_speed``)."""
    return speed.clamp(min=DEVIATIONS.steering_min_speed)


def lane_keeping_steering(lateral: Tensor, heading_error: Tensor, speed: Tensor) -> Tensor:
    """highway-env's ``steering_control`` on a straight lane: `lateral` offset from the target
    lane's centre, `heading_error` = heading - lane heading; at :func:`steering_speed` (at least
    3 m/s, so highway-env's ``not_zero`` on the speed is the identity here)."""
    speed = steering_speed(speed)
    lateral_speed = -MODEL.kp_lateral * lateral
    heading_command = torch.arcsin((lateral_speed / speed).clamp(-1, 1))
    heading_ref = heading_command.clamp(-math.pi / 4, math.pi / 4)
    heading_rate = MODEL.kp_heading * wrap_to_pi(heading_ref - heading_error)
    slip = torch.arcsin((MODEL.length / 2 / speed * heading_rate).clamp(-1, 1))
    steering = torch.atan(2 * torch.tan(slip))
    return steering.clamp(-MODEL.max_steering, MODEL.max_steering)


def bicycle_step(
    x: Tensor, y: Tensor, heading: Tensor, speed: Tensor, steering: Tensor, accel: Tensor, dt: float
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """One Euler step of highway-env's kinematic bicycle (``Vehicle.step``), the new speed
    floored at ``DEVIATIONS.min_speed``."""
    beta = torch.atan(0.5 * torch.tan(steering))
    x = x + speed * torch.cos(heading + beta) * dt
    y = y + speed * torch.sin(heading + beta) * dt
    heading = heading + speed * torch.sin(beta) / (MODEL.length / 2) * dt
    return x, y, heading, (speed + accel * dt).clamp(min=DEVIATIONS.min_speed)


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
    other_size: tuple[float, float] | None = None,
    offset_before: tuple[Tensor, Tensor] | None = None,
) -> Tensor:
    """Whether rectangles i (``length x width``) and j (`other_size`, the same by default)
    overlap, elementwise over broadcastable tensors: the separating-axis test on the four edge
    normals, with strict separation as highway-env's polygon test. With `offset_before`, j's
    centre relative to i's (dx, dy) at the start of an interval that ends at the given poses,
    whether they overlap at any time in it: an axis separates them only where it does at both
    ends and on the same side (the relative motion swept as highway-env's ``will_intersect``,
    at the end poses' headings)."""
    length_j, width_j = other_size or (length, width)
    dx, dy = xj - xi, yj - yi
    rel = hj - hi
    c, s = torch.cos(rel).abs(), torch.sin(rel).abs()
    reaches = (
        (
            hi,
            length / 2 + length_j / 2 * c + width_j / 2 * s,
            width / 2 + length_j / 2 * s + width_j / 2 * c,
        ),
        (
            hj,
            length_j / 2 + length / 2 * c + width / 2 * s,
            width_j / 2 + length / 2 * s + width / 2 * c,
        ),
    )
    separated = torch.zeros_like(dx, dtype=torch.bool)
    for h, reach_u, reach_v in reaches:
        cos_h, sin_h = torch.cos(h), torch.sin(h)
        for (ux, uy), reach in (((cos_h, sin_h), reach_u), ((-sin_h, cos_h), reach_v)):
            end = dx * ux + dy * uy
            if offset_before is None:
                separated = separated | (end.abs() > reach)
            else:
                start = offset_before[0] * ux + offset_before[1] * uy
                low, high = torch.minimum(start, end), torch.maximum(start, end)
                separated = separated | (low > reach) | (high < -reach)
    return ~separated


def corners_inside(
    xi: Tensor,
    yi: Tensor,
    hi: Tensor,
    xj: Tensor,
    yj: Tensor,
    hj: Tensor,
    length: float,
    width: float,
) -> Tensor:
    """highway-env's ``rotated_rectangles_intersect`` for two ``length x width`` rectangles:
    whether a corner, edge midpoint or the centre of one lies in the other, with its
    point-in-rectangle test (which rotates the offset by +angle) kept as it is."""
    half_l, half_w = length / 2, width / 2
    dims = max(v.dim() for v in (xi, yi, hi, xj, yj, hj))
    lx, ly = torch.tensor(
        [
            [-half_l, -half_l, half_l, half_l, 0.0, -half_l, half_l, 0.0, 0.0],
            [-half_w, half_w, half_w, -half_w, 0.0, 0.0, 0.0, -half_w, half_w],
        ],
        dtype=xi.dtype,
        device=xi.device,
    ).view(2, 9, *[1] * dims)  # the points lead: whole contiguous slices, an outer ``any``
    cos_i, sin_i, cos_j, sin_j = torch.cos(hi), torch.sin(hi), torch.cos(hj), torch.sin(hj)

    def inside(xa, ya, ca, sa, xb, yb, cb, sb):
        px = xa + ca * lx - sa * ly - xb
        py = ya + sa * lx + ca * ly - yb
        u, v = cb * px - sb * py, sb * px + cb * py
        return ((u.abs() <= half_l) & (v.abs() <= half_w)).any(0)

    i, j = (xi, yi, cos_i, sin_i), (xj, yj, cos_j, sin_j)
    return inside(*i, *j) | inside(*j, *i)


def polygon_collision(
    a: tuple[Tensor, Tensor, Tensor],
    b: tuple[Tensor, Tensor, Tensor],
    displacement_a: Tensor,
    displacement_b: Tensor,
    length: float,
    width: float,
) -> tuple[Tensor, Tensor, Tensor]:
    """highway-env's ``are_polygons_intersecting`` for pairs of ``length x width`` boxes
    ``(x, y, heading)`` moving by ``displacement [..., 2]``: (intersecting now, will intersect,
    the translation ``[..., 2]`` that separates a from b)."""
    corners_a, corners_b = box_corners(*a, length, width), box_corners(*b, length, width)
    normals = []
    for corners in (corners_a, corners_b):
        edge = corners.roll(-1, dims=-2) - corners
        normal = torch.stack([-edge[..., 1], edge[..., 0]], -1)
        normals.append(normal / normal.norm(dim=-1, keepdim=True))
    normals = torch.cat(normals, -2)  # [..., 8, 2]
    proj_a = normals @ corners_a.transpose(-1, -2)  # [..., 8, 4]
    proj_b = normals @ corners_b.transpose(-1, -2)
    min_a, max_a = proj_a.amin(-1), proj_a.amax(-1)
    min_b, max_b = proj_b.amin(-1), proj_b.amax(-1)
    intersecting = (_interval_distance(min_a, max_a, min_b, max_b) <= 0).all(-1)
    swept = (normals * (displacement_a - displacement_b)[..., None, :]).sum(-1)
    min_a = min_a + swept.clamp(max=0)
    max_a = max_a + swept.clamp(min=0)
    distance = _interval_distance(min_a, max_a, min_b, max_b)
    will_intersect = (distance <= 0).all(-1)
    k = distance.abs().argmin(-1, keepdim=True)
    axis = normals.gather(-2, k[..., None].expand(*k.shape, 2)).squeeze(-2)
    centre = torch.stack([a[0] - b[0], a[1] - b[1]], -1)
    axis = torch.where(((centre * axis).sum(-1) > 0)[..., None], axis, -axis)
    return intersecting, will_intersect, distance.gather(-1, k).abs() * axis


def _interval_distance(min_a: Tensor, max_a: Tensor, min_b: Tensor, max_b: Tensor) -> Tensor:
    return torch.where(min_a < min_b, min_b - max_a, min_a - max_b)
