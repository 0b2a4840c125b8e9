"""The collision classes (``bida.envs.core.collision``) on hand-made cases."""

from __future__ import annotations

import math

import torch

from bida.envs.core import collision
from bida.envs.core.vehicle import MODEL


def role(dx: float, dy: float, heading: float, priority=None, ego_priority=None) -> str:
    t = lambda v: None if v is None else torch.tensor(float(v))  # noqa: E731
    code = collision.vehicle_role(
        t(dx), t(dy), t(0.0), t(heading), t(priority), t(ego_priority), MODEL.length
    )
    return collision.ROLES[int(code)]


def test_vehicle_roles_from_the_partners_pose_in_the_ego_frame():
    assert role(4.0, 0.5, 0.1) == "leader"
    assert role(-4.5, 0.0, -0.2) == "follower"
    assert role(1.0, 2.0, 0.0) == "side"
    assert role(1.0, 3.0, math.pi / 2) == "side"  # the highway: no priorities
    assert role(2.0, 3.0, math.pi / 2, priority=3, ego_priority=0) == "priority"
    assert role(2.0, 3.0, -math.pi / 2, priority=0, ego_priority=2) == "crossing"
    assert role(4.0, 0.0, 2 * math.pi + 0.1, priority=3, ego_priority=0) == "leader"  # wrapped
    codes = torch.tensor([collision.ROLES.index("leader"), collision.ROLES.index("crossing")])
    wrecked = collision.wreck_role(codes, torch.tensor([False, True]))
    assert [collision.ROLES[c] for c in wrecked.tolist()] == ["leader", "wreck"]


def test_partner_is_the_touching_road_user_else_the_road_edge():
    gaps = torch.tensor([[3.0, 0.0, 1.0], [2.0, 1.0, 0.5], [0.0, 4.0, 4.0]])
    pedestrian = torch.tensor([[False, True, False]] * 3)
    offroad = torch.tensor([False, True, False])
    index, kind = collision.partner(gaps, pedestrian, offroad)
    assert index.tolist() == [1, 2, 0]
    assert [collision.WITH[k] for k in kind.tolist()] == ["pedestrian", "offroad", "vehicle"]


def test_junction_and_lane_phases():
    index = torch.tensor([0, 0, 1, 2])
    to_mouth = torch.tensor([20.0, 3.0, -5.0, -30.0])
    phases = collision.junction_phase(index, to_mouth, at_line=6.0)
    assert [collision.PHASES[p] for p in phases.tolist()] == ["approach", "at_line", "arc", "exit"]
    lanes = collision.lane_phase(torch.tensor([True, False]))
    assert [collision.PHASES[p] for p in lanes.tolist()] == ["lane_change", "lane_keeping"]
    names = collision.names(2, collision.PEDESTRIAN_ROLE + 1, 2, ("side", "west"))
    assert names == {
        "collision_with": "pedestrian",
        "collision_role": "pedestrian:west",
        "collision_phase": "at_line",
    }
