"""What a collision was: with whom, the partner's role, and the ego's phase of the task, decided
once, at the simulation step the ego first crashes, by the same rule in both backends.

* ``collision_with``: ``vehicle`` or ``pedestrian`` (the road user whose box is nearest the ego's,
  in contact), else ``offroad``.
* ``collision_role`` of a vehicle, from its pose in the ego's frame: ``leader`` (heading within
  45 degrees of the ego's, ahead of the ego's front half) and ``follower`` (behind), ``side``
  (alongside, or on the highway any other angle); at the T a vehicle at a larger angle is
  ``priority`` when its lane outranks the ego's, else ``crossing``; whatever its pose, a vehicle
  that had crashed before the simulation step (a wreck, sliding on) is a ``wreck``. A
  pedestrian's role is its crosswalk, ``pedestrian:<name>``.
* ``collision_phase``: at the T ``approach``, ``at_line`` (within ``at_line_distance`` of the
  junction mouth on the side road: the crosswalk and the give-way line), ``arc`` (the turn),
  ``exit`` (the westbound lane); on the highway ``lane_change`` (the ego's lane is not its target
  lane) or ``lane_keeping``.

Codes are small integers (0: no collision) so the batched world keeps them as tensors;
:func:`names` turns them into the strings of ``episodes.csv``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

KEYS = ("collision_with", "collision_role", "collision_phase")
"""The three codes, in the order the world stores them and the info dicts name them."""
WITH = ("", "vehicle", "pedestrian", "offroad")
ROLES = ("", "leader", "follower", "side", "priority", "crossing", "wreck")
PHASES = ("", "approach", "at_line", "arc", "exit", "lane_keeping", "lane_change")
PEDESTRIAN_ROLE = len(ROLES)  # + the crosswalk's index
ALIGNED = math.pi / 4  # [rad] a partner heading within this of the ego's drives along with it


def partner(gaps: Tensor, pedestrian: Tensor, offroad: Tensor) -> tuple[Tensor, Tensor]:
    """The collision partner ``[...]`` (index into the other road users ``[..., M]`` by their
    box `gaps` to the ego, inf where absent) and ``collision_with`` codes; an ego off the road
    touching nobody collided with the road edge."""
    gap, index = gaps.min(-1)
    touching = gap <= 0.0
    kind = torch.where(
        pedestrian.gather(-1, index[..., None])[..., 0],
        WITH.index("pedestrian"),
        WITH.index("vehicle"),
    )
    offroad_code = torch.full_like(kind, WITH.index("offroad"))
    return index, torch.where(touching | ~offroad, kind, offroad_code)


def vehicle_role(
    dx: Tensor,
    dy: Tensor,
    ego_heading: Tensor,
    heading: Tensor,
    priority: Tensor | None,
    ego_priority: Tensor | None,
    length: float,
) -> Tensor:
    """``collision_role`` codes of vehicles at offsets (`dx`, `dy`) from the ego with `heading`
    (lane `priority` against the ego's at the T; None on the highway)."""
    along = dx * torch.cos(ego_heading) + dy * torch.sin(ego_heading)
    angle = torch.remainder(heading - ego_heading + math.pi, 2 * math.pi) - math.pi
    aligned = angle.abs() <= ALIGNED
    role = torch.full_like(along, ROLES.index("side"), dtype=torch.long)
    role = torch.where(aligned & (along > length / 2), ROLES.index("leader"), role)
    role = torch.where(aligned & (along < -length / 2), ROLES.index("follower"), role)
    if priority is not None and ego_priority is not None:
        across = torch.where(
            priority > ego_priority, ROLES.index("priority"), ROLES.index("crossing")
        )
        role = torch.where(aligned, role, across)
    return role


def wreck_role(role: Tensor, wreck: Tensor) -> Tensor:
    """`role` codes, ``wreck`` where the partner had crashed before the simulation step."""
    return torch.where(wreck, ROLES.index("wreck"), role)


def junction_phase(route_index: Tensor, to_mouth: Tensor, at_line: float) -> Tensor:
    """T phase codes from the ego's lane index along its route (0 side road, 1 arc, 2 exit) and
    its distance to the junction mouth [m]."""
    before = torch.where(to_mouth > at_line, PHASES.index("approach"), PHASES.index("at_line"))
    return torch.where(
        route_index == 0,
        before,
        torch.where(route_index == 1, PHASES.index("arc"), PHASES.index("exit")),
    )


def lane_phase(changing: Tensor) -> Tensor:
    """Highway phase codes: changing lanes or keeping one."""
    return torch.where(changing, PHASES.index("lane_change"), PHASES.index("lane_keeping"))


def names(kind: int, role: int, phase: int, crosswalks: tuple[str, ...] = ()) -> dict[str, str]:
    """The ``episodes.csv`` strings of a collision's codes."""
    if role >= PEDESTRIAN_ROLE:
        role_name = f"pedestrian:{crosswalks[role - PEDESTRIAN_ROLE]}"
    else:
        role_name = ROLES[role]
    return dict(zip(KEYS, (WITH[kind], role_name, PHASES[phase]), strict=True))
