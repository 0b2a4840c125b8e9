"""The TorchRL wrapping that scripts, notebooks and training use."""

from __future__ import annotations

import torch

from bida.config import compose
from bida.envs import make_env
from bida.envs.core.info import INFO_KEYS


def test_make_env_carries_info_into_the_tensordict():
    cfg = compose(["env=intersection", "env.vehicles_count=6"])
    env = make_env(cfg, seed=0)
    td = env.rollout(4, break_when_any_done=False)
    assert td["observation"].shape == (4, 11, 8)
    assert td["action"].shape == (4, 3)
    for key, dtype in INFO_KEYS.items():
        assert td["next", key].dtype == dtype
    assert torch.isfinite(td["next", "reward"]).all()
    assert (td["next", "reward_efficiency"] >= 0).all()


def test_make_env_seeding_is_reproducible():
    cfg = compose(["env.vehicles_count=10"])
    rollouts = []
    for _ in range(2):
        torch.manual_seed(0)  # the random policy of `rollout` draws from torch's generator
        rollouts.append(make_env(cfg, seed=3).rollout(3, break_when_any_done=False))
    torch.testing.assert_close(rollouts[0]["observation"], rollouts[1]["observation"])
    torch.testing.assert_close(rollouts[0]["next", "reward"], rollouts[1]["next", "reward"])


def test_parallel_env_workers():
    cfg = compose(["env.vehicles_count=10"])
    env = make_env(cfg, num_envs=2, seed=0)
    try:
        td = env.rollout(2, break_when_any_done=False)
        assert td.batch_size == (2, 2)
        assert td["next", "crashed"].shape == (2, 2)
    finally:
        env.close()
