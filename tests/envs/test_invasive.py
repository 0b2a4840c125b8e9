"""The invasive-action definition (``bida.envs.core.invasive``): its unit cases on hand-made
sequences, then scenes of both scenarios where highway-env and the batched world count alike."""

from __future__ import annotations

import pytest
import torch

from bida.envs.convert import scene_world
from bida.envs.core import invasive
from bida.envs.core.collision import PHASES
from bida.envs.core.config import HighwayConfig
from bida.envs.core.metrics import count_onsets
from tests.helpers import (
    INVASIVE_INFO,
    bare_highway,
    put_on_lane,
    waiting_at_the_line,
)

P = HighwayConfig()
T = torch.tensor
CUT_IN, JUNCTION, CROSSWALK, OTHER = range(4)


def vehicle(accel: float, follower: bool = True, yielding: bool = False) -> invasive.Forcing:
    """One road user, a vehicle braking at `accel` because of the ego."""
    return invasive.Forcing(
        hard=T([accel < P.invasive_decel]),
        holding=T([accel < P.invasive_release]),
        pedestrian=T([False]),
        yielding=T([yielding]),
        follower=T([follower]),
    )


def ego(phase: str = "lane_keeping", manoeuvre: int = 1, since: float = 1.0, accel=0.0):
    return invasive.ego_now(T(PHASES.index(phase)), T(manoeuvre), T(since), T(accel), P)


def run(sequence) -> tuple[int, list[int]]:
    """Counts over (forcing, ego) steps of one road user: (total, per category)."""
    forced, counted_in = T([False]), T([0])
    total = torch.zeros(4, dtype=torch.long)
    for forcing, e in sequence:
        forced, counted_in, counts = invasive.count(forced, counted_in, forcing, e)
        total += counts
    return int(total.sum()), total.tolist()


def test_a_braking_that_hovers_at_the_threshold_is_one_onset():
    accels = [-2.1, -1.9, -2.2, -1.5, -2.3, -0.5]
    total, per = run([(vehicle(a), ego()) for a in accels])
    hard = T([a < P.invasive_decel for a in accels])
    assert int(count_onsets(hard[:-1], hard[1:])) + int(hard[0]) == 3  # the old rule: 3
    assert total == 1 and per[CUT_IN] == 1  # a recent lane change: a cut-in


def test_one_road_user_counts_once_per_manoeuvre():
    released = [-3.0, -0.5, -3.0]  # braking, released, braking again
    same = [(vehicle(a), ego(manoeuvre=1)) for a in released]
    assert run(same)[0] == 1
    two = [(vehicle(a), ego(manoeuvre=m)) for a, m in zip(released, (1, 1, 2), strict=True)]
    assert run(two)[0] == 2


def test_followers_count_only_when_an_ego_manoeuvre_made_them_brake():
    hard = vehicle(-4.0)
    steady = ego(manoeuvre=0, since=12.0)  # keeps its lane and its speed: their own doing
    assert run([(hard, steady)])[0] == 0
    old_lane_change = ego(manoeuvre=2, since=P.manoeuvre_window + 1.0)
    assert run([(hard, old_lane_change)])[0] == 0
    braking = ego(manoeuvre=0, since=12.0, accel=-3.0)
    assert run([(hard, braking)]) == (1, [0, 0, 0, 1])  # other
    assert run([(hard, ego(manoeuvre=2, since=0.5))]) == (1, [1, 0, 0, 0])  # cut-in


def test_followers_of_an_ego_giving_way_are_excluded_and_priority_traffic_is_not():
    for phase in ("approach", "at_line"):
        assert run([(vehicle(-6.0), ego(phase, manoeuvre=0, accel=-5.0))])[0] == 0
    yielding = vehicle(-6.0, follower=False, yielding=True)
    assert run([(yielding, ego("at_line", manoeuvre=0))]) == (1, [0, 1, 0, 0])
    on_turn = ego("arc", manoeuvre=1, since=9.0)  # stands on the turn: followers count
    assert run([(vehicle(-6.0), on_turn)]) == (1, [0, 1, 0, 0])


def test_a_pedestrian_held_back_is_a_crosswalk_action():
    held = invasive.Forcing(T([True]), T([True]), T([True]), T([False]), T([False]))
    assert run([(held, ego("exit", manoeuvre=2))] * 3) == (1, [0, 0, 1, 0])


def test_manoeuvres_advance_when_the_key_changes():
    manoeuvre, start = invasive.advance_manoeuvre(
        T([2, 3]), T([2, 2]), T([0, 0]), T([0.0, 0.0]), T(5.0)
    )
    assert manoeuvre.tolist() == [0, 1] and start.tolist() == [0.0, 5.0]


def both_count(env, actions, keys=INVASIVE_INFO) -> list[tuple[dict, dict]]:
    """Step a hand-built highway-env scene and its world twin alike; their `keys` of the info
    per step (the counts unless told)."""
    world = scene_world(env, torch.float64)
    steps = []
    for action in actions:
        *_, info = env.step(action)
        out = world.step(T([action]))
        steps.append(({k: float(info[k]) for k in keys}, {k: float(out[k][0]) for k in keys}))
    return steps


def test_a_cut_in_is_counted_alike_in_both_backends():
    env = bare_highway()
    lane = env.vehicle.lane_index
    ego_s = env.vehicle.lane.local_coordinates(env.vehicle.position)[0]
    left = (lane[0], lane[1], lane[2] - 1)
    put_on_lane(env, left, ego_s - 18.0, 30.0)  # fast, close behind in the lane the ego takes
    steps = both_count(env, [env.action_type.actions_indexes["LANE_LEFT"]] + [1] * 3)
    for ours, theirs in steps:
        assert ours == theirs
    assert steps[-1][0]["invasive_cut_in"] == 1


def test_followers_of_an_ego_at_the_give_way_line_brake_without_invasive_actions():
    """... and without eq. 8's charge: its braking is not the ego's doing."""
    keys = (*INVASIVE_INFO, "reward_interaction")
    steps = both_count(waiting_at_the_line(), [0] * 4, keys)  # the ego waits: SLOWER
    for ours, theirs in steps:
        assert ours == pytest.approx(theirs)
    last = steps[-1][0]
    assert last["hard_braking_onsets"] >= 1  # the follower brakes hard behind the ego ...
    assert last["invasive_actions"] == 0  # ... which gives way: no invasive action
    assert all(ours["reward_interaction"] == 0.0 for ours, _ in steps)


def test_a_follower_of_a_braking_ego_is_counted_alike_in_both_backends():
    env = bare_highway()
    lane = env.vehicle.lane_index
    ego_s = env.vehicle.lane.local_coordinates(env.vehicle.position)[0]
    put_on_lane(env, lane, ego_s - 25.0, 25.0)
    slower = env.action_type.actions_indexes["SLOWER"]
    steps = both_count(env, [slower] * 3)
    for ours, theirs in steps:
        assert ours == theirs
    assert steps[-1][0]["invasive_other"] == 1
