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


class Scripted:
    """Continuous controls of the ego by a fixed law of time, through the controller protocol of
    either backend (highway-env's ``EgoController``, the worlds' ``WorldEgoController``); at
    decision `give_up` it reports no feasible plan."""

    def __init__(self, period: float, give_up: int, report) -> None:
        self.period, self.give_up, self.report = period, give_up, report
        self.decisions = self.steps = 0

    def decide(self, _) -> None:
        self.decisions += 1
        if self.decisions == self.give_up:
            self.report()

    def control(self, _):
        t = torch.tensor([self.steps * self.period], dtype=torch.float64)  # one scene
        self.steps += 1
        return 2.5 * torch.cos(0.7 * t), 0.03 * torch.sin(0.9 * t)


def _positions(env, world) -> tuple[np.ndarray, np.ndarray]:
    u = env.unwrapped
    vehicles = [u.vehicle] + [v for v in u.road.vehicles if v is not u.vehicle]
    reference = np.array([[*v.position, v.speed] for v in vehicles])
    s = world.state
    present = s["present"][0]
    ours = torch.stack([s["x"][0], s["y"][0], s["speed"][0]], -1)[present].numpy()
    return reference, ours


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_an_ego_controller_drives_the_worlds_ego_as_highway_envs(scenario):
    # the same scene in both backends, the ego driven by the same continuous controls (not its
    # meta-actions' controllers) and told at the third decision that no plan is feasible
    env, world = twin(scenario, 2)
    _, free = twin(scenario, 2)  # the world's own controllers, for contrast
    period = 1.0 / world.p.simulation_frequency
    ours = Scripted(period, 3, lambda: world.report_no_feasible_plan(torch.tensor([True])))
    reference = Scripted(period, 3, env.unwrapped.report_no_feasible_plan)
    env.unwrapped.vehicle.controller, world.ego_controller = reference, ours
    for decision, action in enumerate(ACTIONS[scenario][:3], start=1):
        _, reward, terminated, _, info = env.step(action)
        out = world.step(torch.tensor([action]))
        assert bool(out["terminated"][0]) == terminated == (decision == 3)
        assert bool(out["no_feasible_plan"][0]) == info["no_feasible_plan"] == terminated
        assert float(out["reward"][0]) == pytest.approx(reward, abs=1e-6)
        assert float(world.state["sim_time"][0]) == pytest.approx(env.unwrapped.sim_time)
        if terminated:  # highway-env stops simulating there, the world's ended scene goes on
            break
        free.step(torch.tensor([action]))
        expected, got = _positions(env, world)
        np.testing.assert_allclose(got, expected, atol=1e-6)
        ego, other = world.state, free.state
        moved = torch.hypot(ego["x"][0, 0] - other["x"][0, 0], ego["y"][0, 0] - other["y"][0, 0])
        assert moved > 0.1  # the controls, not the meta-actions' controllers, drove the ego
    assert ours.decisions == reference.decisions == 3
    frames = world.p.simulation_frequency // world.p.policy_frequency
    assert reference.steps == 2 * frames + 1  # highway-env's last decision: one step


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_a_forecast_from_the_worlds_observation_is_the_scenes_own(scenario):
    """One observation of every scene (what a batched lower level takes per plan) gives each
    scene the forecast it gets observed alone: the same road users now and the same roll."""
    from bida.envs.world.forecast import Forecast, make_reaction, observe

    world = seeded_world(scenario_spec(scenario).config(vehicles_count=8), 41, 3)
    for action in ACTIONS[scenario][:4]:
        world.step(torch.full((3,), action))
    reaction = make_reaction(world)
    observation = observe(world, reaction)
    t = torch.arange(9, dtype=world.dtype) * 0.25
    for i in range(3):
        alone, shared = Forecast(world, i, reaction), Forecast(world, i, reaction, observation)
        assert torch.equal(alone.present, shared.present) and alone.present.any()
        for a, b in zip(alone.now(), shared.now(), strict=True):
            assert torch.equal(a, b)
        s = world.state
        x, y, heading, speed = (s[key][i, 0].expand(2, 1) for key in ("x", "y", "heading", "speed"))
        ego = (x + speed * torch.cos(heading) * t, y + speed * torch.sin(heading) * t)
        ego = (*ego, heading.expand(-1, 9), speed.expand(-1, 9))
        for a, b in zip(alone.roll(*ego, 0.25), shared.roll(*ego, 0.25), strict=True):
            assert torch.equal(a, b)
    scenes = [Forecast(world, i, reaction, observation).now()[0] for i in range(3)]
    assert not torch.equal(scenes[0], scenes[1])  # each its own scene


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_forecasts_rolled_together_are_each_scenes_own(scenario):
    from bida.envs.world.forecast import Forecast, make_reaction, roll_together

    world = seeded_world(scenario_spec(scenario).config(vehicles_count=8), 40, 4)
    for action in ACTIONS[scenario][:4]:  # traffic under way, pedestrians on the crosswalks
        world.step(torch.full((4,), action))
    reaction = make_reaction(world)
    forecasts = [Forecast(world, i, reaction) for i in range(4)]
    generator = torch.Generator().manual_seed(0)
    egos = []
    for i, candidates in enumerate((1, 3, 2, 5)):
        s = world.state
        start = [s[key][i, 0].expand(candidates, 1) for key in ("x", "y", "heading", "speed")]
        speed = start[3] + torch.rand(candidates, 1, generator=generator) * 4 - 2
        t = torch.arange(13) * 0.25
        x = start[0] + speed * torch.cos(start[2]) * t
        y = start[1] + speed * torch.sin(start[2]) * t
        egos.append((x, y, start[2].expand(-1, 13), speed.expand(-1, 13)))
    together = roll_together(forecasts, egos, 0.25)
    moved = 0.0
    for forecast, ego, motion in zip(forecasts, egos, together, strict=True):
        alone = forecast.roll(*ego, 0.25)
        for a, b in zip(alone, motion, strict=True):
            torch.testing.assert_close(b, a, rtol=0, atol=1e-5)
        moved = max(moved, float((alone.x[..., -1] - alone.x[..., 0]).abs().max()))
    assert moved > 5.0  # the road users moved over the 3 s
    with pytest.raises(ValueError, match="share one reaction"):
        roll_together([forecasts[0], Forecast(world, 1)], egos[:2], 0.25)
