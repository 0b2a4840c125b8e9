"""The batched worlds classify each collision as highway-env does (the same scenes, the same
random actions, the same codes at the end)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from bida.envs.core import collision
from tests.helpers import twin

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
