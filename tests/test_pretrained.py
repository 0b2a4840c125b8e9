"""The networks shipped with the package: they load, drive episodes with no ``checkpoint``
given, and a training run becomes one with ``python -m bida.rl.pretrained``."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil

import pytest
import torch
from tensordict import TensorDict

from bida.config import compose, shipped_networks
from bida.deciders import make_search_policy
from bida.envs.core.registry import make_world
from bida.envs.make import scenario_params
from bida.errors import ConfigError
from bida.evaluate import run_batched_episodes
from bida.rl import load_agent, pretrained
from bida.rl.checkpoint import read_checkpoint
from tests.helpers import run_cli


@pytest.mark.parametrize(
    ("env", "variant"),
    [("highway", None), ("highway", pretrained.SAFE_LANE_CHANGES), ("intersection", None)],
)
def test_the_shipped_networks_load_and_say_how_they_were_made(env, variant):
    run = pretrained.shipped_run(env, variant)
    meta = json.loads((run / "checkpoints" / "meta.json").read_text())
    assert meta["env"] == env and meta["algo"] == "sac"
    assert meta["command"].startswith("python -m bida.train algo=sac")
    assert f"env={env}" in meta["command"]
    assert ("env.ego_safe_lane_changes=true" in meta["command"]) == (variant is not None)
    actor, value = load_agent(run, env=env, algo="sac")
    obs = TensorDict(observation=torch.zeros(2, *meta["obs_shape"]), batch_size=[2])
    assert actor.get_dist(obs).probs.shape == (2, meta["n_actions"])
    assert (run / "checkpoints" / "last.pt").stat().st_size < 4_000_000


def test_the_shipped_networks_drive_batched_episodes_when_no_checkpoint_is_given():
    over = [
        "env=highway",
        "env.backend=torch",
        "eval.closed_loop=false",
        "method=sac",
        "eval.episodes=4",
    ]
    rows = run_batched_episodes(compose([*over, "eval.progress=false", "env.duration=5"]))
    assert len(rows) == 4 and all(not r.error and r.decisions > 0 for r in rows)


def test_python_m_bida_evaluate_method_bida_runs_on_the_shipped_networks(tmp_path):
    run = run_cli(
        "bida.evaluate",
        "method=bida",
        "env=intersection",
        "eval.episodes=1",
        "env.duration=3",
        "search.simulations=8",
        f"hydra.run.dir={tmp_path}",
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    with (tmp_path / "episodes.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert row["method"] == "bida" and not row["error"] and int(row["decisions"]) > 0
    shipped = pretrained.shipped_run("intersection") / "checkpoints" / "last.pt"
    settings = json.loads((tmp_path / "evaluation.json").read_text())
    assert hashlib.sha256(shipped.read_bytes()).hexdigest() in json.dumps(settings)


def test_without_shipped_networks_a_missing_checkpoint_is_an_error(tmp_path, monkeypatch):
    monkeypatch.setattr(pretrained, "PRETRAINED", tmp_path)
    with pytest.raises(ConfigError) as error:
        compose(["method=bida", "env=intersection"])
    assert error.value.key == "checkpoint"
    compose(["method=rule", "env=intersection"])  # methods without networks need none


def test_a_training_run_becomes_a_shipped_checkpoint_with_the_same_networks(smoke_run, tmp_path):
    command = "python -m bida.train algo=sac env=intersection train=smoke"
    folder = pretrained.write_pretrained(smoke_run, command, out=tmp_path / "shipped")
    saved = read_checkpoint(folder)
    assert "algo_state" not in saved and saved["meta"]["command"] == command
    obs = TensorDict(observation=torch.randn(5, 11, 8), batch_size=[5])
    (actor, value), (actor2, value2) = load_agent(smoke_run), load_agent(folder.parent)
    assert torch.equal(actor.get_dist(obs).logits, actor2.get_dist(obs).logits)
    assert torch.equal(value(obs.clone())["state_value"], value2(obs.clone())["state_value"])
    assert (folder / "last.pt").stat().st_size < (
        smoke_run / "checkpoints" / "last.pt"
    ).stat().st_size


def shipped_run_with_meta(tmp_path, **fields):
    """A copy of the shipped highway run whose checkpoint meta also holds `fields`: the run, its
    meta file and the meta as shipped."""
    run = tmp_path / "run"
    shutil.copytree(pretrained.shipped_run("highway"), run)
    meta_path = run / "checkpoints" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, **fields}))
    return run, meta_path, meta


def test_bida_backs_up_with_the_discount_its_value_network_was_trained_with(tmp_path):
    """search.gamma null (the default): the checkpoint's gamma; set: the one given; a
    checkpoint older than the record: 0.95."""
    run, meta_path, meta = shipped_run_with_meta(tmp_path, gamma=0.9)

    def discount(*overrides: str) -> float:
        cfg = compose(["method=bida", "env=highway", "env.vehicles_count=4", *overrides])
        return make_search_policy(cfg, make_world(scenario_params(cfg), 1)).config.discount

    assert discount() == 0.95  # the shipped networks: SAC's
    assert discount(f"checkpoint={run}") == 0.9
    assert discount(f"checkpoint={run}", "search.gamma=0.5") == 0.5
    del meta["gamma"]
    meta_path.write_text(json.dumps(meta))
    assert discount(f"checkpoint={run}") == 0.95


def test_bida_says_when_it_searches_under_another_reward_than_its_networks(tmp_path, caplog):
    """A run trained with reward.collision_value=-30 searched under the default reward: one
    warning naming the key and the trained value; none when the reward is the run's or the
    checkpoint has no record of it (the shipped networks)."""
    trained = {**dict(compose(["env=highway"]).reward), "collision_value": -30.0}
    run, _, _ = shipped_run_with_meta(tmp_path, reward=trained)

    def warnings(*overrides: str) -> list[str]:
        caplog.clear()
        cfg = compose(["method=bida", "env=highway", "env.vehicles_count=4", *overrides])
        with caplog.at_level("WARNING", logger="bida.deciders"):
            make_search_policy(cfg, make_world(scenario_params(cfg), 1))
        return [r.getMessage() for r in caplog.records if r.name == "bida.deciders"]

    (message,) = warnings(f"checkpoint={run}")
    assert "reward.collision_value=-30.0" in message and "uses -10.0" in message
    assert warnings(f"checkpoint={run}", "reward.collision_value=-30") == []
    assert warnings() == []  # the shipped networks' checkpoints hold no reward record


@pytest.mark.parametrize(
    ("overrides", "shipped"),
    [
        (["method=bida", "env=highway"], "highway_safe_lane_changes"),
        (["method=bida", "env=highway", "search.safe_lane_changes=false"], "highway"),
        (["method=sac", "env=highway"], "highway"),
        (
            ["method=sac", "env=highway", "env.ego_safe_lane_changes=true"],
            "highway_safe_lane_changes",
        ),
        (["method=bida", "env=intersection"], "intersection"),
    ],
)
def test_a_run_takes_the_networks_shipped_for_the_mdp_its_decider_acts_in(overrides, shipped):
    assert shipped_networks(compose(overrides)).name == shipped
