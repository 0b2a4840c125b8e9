"""The batched worlds classify each collision as highway-env does (the same scenes, the same
random actions, the same codes at the end)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from highway_env.utils import are_polygons_intersecting

from bida.envs.convert import scene_world
from bida.envs.core import collision
from bida.envs.world.models import MODEL, rectangles_overlap
from tests.helpers import bare_highway, put_on_lane, twin

ACTIONS = {"highway": 5, "intersection": 3}


@pytest.mark.parametrize("scenario", sorted(ACTIONS))
def test_collision_classes_agree_with_highway_env(scenario):
    seen = []
    for seed in range(40):
        env, world = twin(scenario, seed, duration=15)
        rng = np.random.default_rng(seed)
        for _ in range(30):
            action = int(rng.integers(ACTIONS[scenario]))
            _, _, terminated, truncated, info = env.step(action)
            out = world.step(torch.tensor([action]))
            if terminated or truncated:
                break
        assert bool(out["crashed"][0]) == bool(info["crashed"])
        if info["crashed"]:
            codes = [int(info[key]) for key in collision.KEYS]
            assert [int(out[key][0]) for key in collision.KEYS] == codes
            assert codes[0] != 0 and codes[2] != 0
            seen.append(tuple(codes))
        if len(seen) >= 4 and len({c[:2] for c in seen}) >= 2:
            return
    pytest.fail(f"too few collisions to compare: {seen}")


def _polygon(x: float, y: float, heading: float) -> np.ndarray:
    """highway-env's ``Vehicle.polygon`` of a ``MODEL`` box (closed: the first corner again)."""
    half = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1], [-1, -1]]) * [MODEL.length, MODEL.width]
    c, s = np.cos(heading), np.sin(heading)
    return half / 2 @ np.array([[c, s], [-s, c]]) + [x, y]


def test_the_swept_box_test_is_highway_envs_will_intersect():
    """`rectangles_overlap` with the offset at an interval's start (the search model's contact
    test) against highway-env's ``are_polygons_intersecting(...)[1]`` for boxes that move by
    their displacements from the start: the same verdicts, on pairs where the motion decides."""
    rng = np.random.default_rng(0)
    decided = 0
    for _ in range(2000):
        xi, yi, xj, yj = rng.uniform(-6, 6, 4)
        hi, hj = rng.uniform(-np.pi, np.pi, 2)
        da, db = rng.uniform(-3, 3, (2, 2))
        now, will, _ = are_polygons_intersecting(_polygon(xi, yi, hi), _polygon(xj, yj, hj), da, db)
        end = [torch.tensor(v) for v in (xi + da[0], yi + da[1], hi, xj + db[0], yj + db[1], hj)]
        ours = rectangles_overlap(
            *end,
            MODEL.length,
            MODEL.width,
            offset_before=(torch.tensor(xj - xi), torch.tensor(yj - yi)),
        )
        assert bool(ours) == will
        decided += will and not now
    assert decided > 100


@pytest.mark.parametrize("wrecked", [False, True])
def test_a_wreck_the_ego_runs_into_is_classified_as_one_in_both_backends(wrecked):
    """A standing vehicle ahead in the ego's lane: a ``leader`` when it is only standing, a
    ``wreck`` when it had crashed before (in highway-env and the batched world alike)."""
    env = bare_highway()
    lane = env.vehicle.lane_index
    ahead = put_on_lane(
        env, lane, env.vehicle.lane.local_coordinates(env.vehicle.position)[0] + 25.0, 0.0
    )
    ahead.crashed = wrecked
    world = scene_world(env, torch.float64)
    idle = env.unwrapped.action_type.actions_indexes["IDLE"]
    for _ in range(20):
        _, _, terminated, _, info = env.step(idle)
        out = world.step(torch.tensor([idle]))
        if terminated:
            break
    assert info["crashed"] and bool(out["crashed"][0])
    codes = [int(info[key]) for key in collision.KEYS]
    assert [int(out[key][0]) for key in collision.KEYS] == codes
    assert collision.ROLES[codes[1]] == ("wreck" if wrecked else "leader")
