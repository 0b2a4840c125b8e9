"""The audit's rollouts: a first action, then a rule, until a collision under the model."""

from __future__ import annotations

import torch

from bida.audit import rollout_crashes
from bida.envs.core.config import IntersectionConfig
from bida.envs.world.highway import LANE_RIGHT
from bida.envs.world.intersection import FASTER, SLOWER, IntersectionWorld
from bida.envs.world.models import MODEL
from bida.search import make_model
from bida.search.config import Prediction
from tests.helpers import cut_in_scene


def test_a_rollout_into_the_oncoming_vehicle_crashes_and_braking_does_not():
    """The ego 8 m before the mouth; an eastbound vehicle from x = -30 at 12 m/s reaches the
    ego's path when the ego does under FASTER (the search tests' scene)."""
    world = IntersectionWorld(IntersectionConfig(vehicles_count=1), batch=1)
    s = world.state
    s["y"][0, 0] = 17.5
    s["x"][0, 1], s["y"][0, 1], s["heading"][0, 1], s["speed"][0, 1] = -30.0, 1.75, 0.0, 12.0
    s["present"][0, 1] = True
    for key, value in (("walk_x", 1e4), ("walk_y", 1e4), ("walk_v", 0.0)):
        s[key] = torch.full_like(s[key], value)
    model = make_model(world, 0.125)
    root = model.root(world)
    first = torch.tensor([[FASTER, SLOWER]])
    held = lambda out, legal, first: first  # noqa: E731
    assert rollout_crashes(model, root, first, held, decisions=6).tolist() == [[True, False]]
    assert rollout_crashes(model, root, first, held, decisions=1).tolist() == [[False, False]]


def test_a_lane_change_the_criterion_refuses_is_rolled_out_as_idle():
    """The ego on lane 1, a vehicle on lane 2 12 m behind it, 8 m/s faster: LANE_RIGHT into its
    path collides under the constant-velocity model; where MOBIL's safety criterion rules the
    lane change out (the search's ``safe_lane_changes``), the audit holds the lane instead."""
    world = cut_in_scene(faster=8.0)
    first = torch.tensor([[LANE_RIGHT]])
    held = lambda out, legal, first: first  # noqa: E731
    crashes = {}
    for braking in (None, MODEL.lane_change_max_braking):
        model = make_model(world, 0.125, Prediction.cv, lane_change_braking=braking)
        crashes[braking] = rollout_crashes(model, model.root(world), first, held, decisions=3)
    assert crashes[None].tolist() == [[True]]
    assert crashes[MODEL.lane_change_max_braking].tolist() == [[False]]
