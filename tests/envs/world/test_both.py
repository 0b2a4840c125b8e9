"""What both batched worlds promise alike: the observation of highway-env, a seeded TorchRL env
with partial auto-reset, scenes that do not interact within a batch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from bida.config import compose
from bida.envs import make_env
from bida.envs.core.registry import make_world, scenario_spec, seeded_world
from tests.helpers import twin

ACTIONS = {"highway": [1, 0, 3, 1, 4, 2], "intersection": [2, 1, 2, 2, 0, 2]}
"""A few meta-actions of each scenario that change lane and speed."""


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_observations_agree_with_highway_env(scenario):
    env, world = twin(scenario, 3)
    compared = 0
    for action in ACTIONS[scenario]:
        obs, _, terminated, truncated, _ = env.step(action)
        world.step(torch.tensor([action]))
        if terminated or truncated:
            break
        np.testing.assert_allclose(world.observe()[0].numpy(), obs, atol=1e-5)
        compared += 1
    assert compared >= 3


@pytest.mark.parametrize(
    ("scenario", "vehicles", "actions", "steps"),
    [("highway", 10, 5, 50), ("intersection", 6, 3, 40)],
)
def test_world_env_auto_resets_and_is_seeded(scenario, vehicles, actions, steps):
    cfg = compose([f"env={scenario}", "env.backend=torch", f"env.vehicles_count={vehicles}"])
    env = make_env(cfg, num_envs=8, seed=3)
    check_env_specs(env)
    assert env.action_spec.shape == (8, actions)
    rollouts = []
    for _ in range(2):
        env = make_env(cfg, num_envs=8, seed=3)
        torch.manual_seed(0)
        rollouts.append(env.rollout(steps, break_when_any_done=False))
    td = rollouts[0]
    assert td.batch_size == (8, steps)
    assert td["next", "done"].sum() > 0  # episodes ended and the scenes were redrawn
    torch.testing.assert_close(td["next", "reward"], rollouts[1]["next", "reward"])
    after_done = td["observation"][:, 1:][td["next", "done"][:, :-1].squeeze(-1)]
    assert (after_done[:, 0, 0] == 1).all()  # a fresh scene's ego row


@pytest.mark.parametrize(
    ("scenario", "keys"), [("highway", ["x"]), ("intersection", ["x", "walk_x"])]
)
def test_world_batches_are_independent(scenario, keys):
    params = scenario_spec(scenario).config(vehicles_count=8)
    world = make_world(params, 4, dtype=torch.float64, seed=1)
    single = make_world(params, 1, dtype=torch.float64)
    single.state[0] = world.state[2].clone()
    single.positions_changed()
    for action in ACTIONS[scenario]:
        world.step(torch.full((4,), action))
        single.step(torch.tensor([action]))
    for key in keys:
        torch.testing.assert_close(single.state[key][0], world.state[key][2])


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_actions_outside_the_meta_action_set_are_refused(scenario):
    world = make_world(scenario_spec(scenario).config(vehicles_count=2), 2)
    world.reset()
    world.step(torch.tensor([0, world.n_actions - 1]))  # the edges of the set are fine
    for bad in ([0, world.n_actions], [-1, 0]):
        with pytest.raises(ValueError, match="actions must lie in"):
            world.step(torch.tensor(bad))


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_a_seeded_scene_is_its_seeds_whatever_the_batch(scenario):
    # bida.evaluate's episode eval.seed + i: the same scene in runs of 7 and of 3 episodes (the
    # world's own generator draws a batch's scenes together: there they differ)
    params = scenario_spec(scenario).config()
    wide, narrow = seeded_world(params, 20, 7), seeded_world(params, 24, 3)
    for key in ("x", "y", "speed", "lane", "present"):
        assert torch.equal(wide.state[key][4:], narrow.state[key])
    drawn_together = make_world(params, 7, seed=20), make_world(params, 3, seed=24)
    assert not torch.equal(drawn_together[0].state["x"][4:], drawn_together[1].state["x"])
