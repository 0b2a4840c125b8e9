"""Composition, validation and one-line errors of the Hydra configuration."""

from __future__ import annotations

import pytest

from bida.config import compose
from bida.envs.core.config import HighwayConfig
from bida.errors import ConfigError
from bida.motion.config import MPCConfig
from bida.search.config import Decision, SearchConfig
from tests.helpers import run_cli


def test_compose_matches_the_cli_defaults():
    cfg = compose([])
    assert cfg.env.name == "highway" and cfg.algo.name == "sac"
    assert cfg.env.vehicles_count == 20 and cfg.env.lanes == 5 and cfg.env.lane_width == 3.5
    assert cfg.env.speed_limit_kmh == 120 and list(cfg.env.sv_speed_kmh) == [80, 120]
    assert cfg.env.simulation_frequency == 20
    t = compose(["env=intersection", "algo=ppo", "env.vehicles_count=10"])
    assert t.env.name == "intersection" and t.algo.name == "ppo" and t.env.vehicles_count == 10
    assert t.env.speed_limit_kmh == 60 and list(t.env.sv_speed_kmh) == [30, 60]
    assert set(t.reward) >= {"success", "safety", "comfort", "efficiency", "interaction"}


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["env.vehicles_count=-3"], "env.vehicles_count"),
        (["env.lanes=abc"], "env.lanes"),
        (["algo=nope"], "algo"),
        (["env=nope"], "env"),
        (["env.vehicle_count=3"], "env.vehicle_count"),
        (["env=intersection", "env.lanes=3"], "env.lanes"),
        (["reward.safety=-1"], "reward.safety"),
        (["algo.lr=0"], "algo.lr"),
        (["method=nope"], "method"),
        (["env.backend=gpu"], "env.backend"),
        (["env.sv_model=nope"], "env.sv_model"),
        (["env=intersection", "env.sv_model=idm_mobil"], "env.sv_model"),
        (["search.decision=best"], "search.decision"),
        (["search.method=mcts"], "search.method"),
        (["motion.mpc.solver=nope"], "motion.mpc.solver"),
        (["algo=trpo", "algo.gae_lambda=2"], "algo.gae_lambda"),
        (["env.policy_frequency=3"], "env.policy_frequency"),
        (["algo.batch_size=1000000"], "algo.batch_size"),
        (["algo.buffer_size=0"], "algo.buffer_size"),
        (["algo.lr=inf"], "algo.lr"),
        (["algo=ppo", "algo.epochs=-1"], "algo.epochs"),
        (["algo=trpo", "algo.critic_epochs=0"], "algo.critic_epochs"),
        (["algo.hidden_sizes=[]"], "algo.hidden_sizes"),
        (["env.interaction_radius=-5"], "env.interaction_radius"),
        (["env=intersection", "env.spawn_gap=-1"], "env.spawn_gap"),
        (["env.ego_speed_kmh=-50"], "env.ego_speed_kmh"),
        (["env.vehicles_count=100000"], "env.vehicles_count"),
        (["method=mcts", "search.simulations=1000000000"], "search.simulations"),
        (["motion.prediction=oracle"], "motion.prediction"),
        (["motion.lattice.fallback_decels=[1.0]"], "motion.lattice.fallback_decels"),
        (["+eval.episode=2"], "eval.episode"),
        (["+foo=1"], "foo"),
        (["algo=ppo", "+algo.epoch=3"], "algo.epoch"),
        (["+motion.lattice.speed=1"], "motion.lattice.speed"),
    ],
)
def test_bad_values_name_their_key(overrides, key):
    with pytest.raises(ConfigError) as error:
        compose(overrides)
    assert error.value.key == key
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(
    ("args", "key"),
    [
        (["env.vehicles_count=-3"], "env.vehicles_count"),
        (["env.lanes=abc"], "env.lanes"),
        (["algo=nope"], "algo"),
        (["-m", "seed=0,1", "env.vehicles_count=1,-3"], "env.vehicles_count"),
        (["+eval.episode=2"], "eval.episode"),
    ],
)
def test_cli_fails_at_start_with_one_line(args, key, tmp_path):
    run = run_cli("bida.evaluate", *args, f"hydra.run.dir={tmp_path}", timeout=120)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {key}:")
    assert not list(tmp_path.glob("*.csv"))


def test_slurm_preset_composes_and_hydra_flags_pass_through():
    run = run_cli("bida.train", "hydra/launcher=slurm", "--cfg", "hydra", timeout=120)
    assert run.returncode == 0, run.stderr
    assert "SlurmLauncher" in run.stdout and "cpus_per_task: 2" in run.stdout


@pytest.mark.parametrize(
    ("build", "key"),
    [
        (lambda: SearchConfig(decision="best"), "decision"),
        (lambda: MPCConfig(solver="newton"), "solver"),
        (lambda: HighwayConfig(sv_model="gipps"), "sv_model"),
    ],
)
def test_choices_are_checked_in_configs_built_in_code(build, key):
    with pytest.raises(ConfigError) as error:
        build()
    assert error.value.key == key


def test_a_choice_given_as_a_string_becomes_its_enum():
    assert SearchConfig(decision="q").decision is Decision.q
