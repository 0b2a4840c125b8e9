"""The audit's rollouts: a first action, then a rule, until a collision under the model."""

from __future__ import annotations

import torch

from bida.audit import rollout_crashes, survivors
from bida.envs.core.config import IntersectionConfig
from bida.envs.world.highway import LANE_RIGHT
from bida.envs.world.intersection import FASTER, IDLE, SLOWER, IntersectionWorld
from bida.envs.world.models import MODEL
from bida.search import make_model
from bida.search.config import Prediction
from tests.helpers import cut_in_scene


def oncoming_scene(ego_y: float, oncoming_x: float) -> IntersectionWorld:
    """The ego on the side road at `ego_y`, an eastbound vehicle from `oncoming_x` at 12 m/s,
    no pedestrians."""
    world = IntersectionWorld(IntersectionConfig(vehicles_count=1), batch=1)
    s = world.state
    s["y"][0, 0] = ego_y
    s["x"][0, 1], s["y"][0, 1], s["heading"][0, 1], s["speed"][0, 1] = oncoming_x, 1.75, 0.0, 12.0
    s["present"][0, 1] = True
    for key, value in (("walk_x", 1e4), ("walk_y", 1e4), ("walk_v", 0.0)):
        s[key] = torch.full_like(s[key], value)
    return world


def test_a_rollout_into_the_oncoming_vehicle_crashes_and_braking_does_not():
    """The ego 8 m before the mouth; an eastbound vehicle from x = -30 at 12 m/s reaches the
    ego's path when the ego does under FASTER (the search tests' scene)."""
    world = oncoming_scene(17.5, -30.0)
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


def test_an_action_is_doomed_only_when_no_action_held_after_it_escapes():
    """Closer to the mouth (ego at y = 12, the oncoming vehicle from x = -20): under a policy
    that always speeds up every first action collides within 3 s, yet SLOWER, and IDLE then
    braking, escape; FASTER does not, whatever is held after it. At 8 m before the mouth with
    the vehicle 30 m off, FASTER then braking still escapes."""
    every = torch.arange(3)[None]
    faster = lambda out, legal, first: torch.full_like(first, FASTER)  # noqa: E731
    verdicts = {}
    for scene in ((12.0, -20.0), (17.5, -30.0)):
        world = oncoming_scene(*scene)
        model = make_model(world, 0.125)
        root = model.root(world)
        policy_crashes = rollout_crashes(model, root, every, faster, decisions=6)
        assert policy_crashes.all()
        verdicts[scene] = survivors(model, root, policy_crashes, decisions=6)[0]
    assert verdicts[12.0, -20.0][[SLOWER, IDLE, FASTER]].tolist() == [True, True, False]
    assert verdicts[17.5, -30.0].all()
