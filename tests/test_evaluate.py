"""``bida.evaluate`` end to end, and the rule-based drivers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from bida.baselines.rule import RuleDriver
from tests.helpers import drive, run_cli, standing_pedestrian


def test_evaluate_cli_writes_episodes_and_results(tmp_path):
    run = run_cli(
        "bida.evaluate",
        "method=rule",
        "env=intersection",
        "env.vehicles_count=6",
        "eval.episodes=2",
        "eval.seed=5",
        f"hydra.run.dir={tmp_path}",
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert [int(r["seed"]) for r in rows] == [5, 6]
    assert {r["outcome"] for r in rows} <= {"success", "collision", "timeout", "no_feasible_plan"}
    assert all(float(r["tracking_error_m"]) < 0.3 for r in rows)  # driven by planner + MPC
    assert {"plans_comfort", "plans_emergency", "mpc_fallbacks"} <= set(rows[0])
    results = json.loads((tmp_path / "results.json").read_text())
    assert results[0]["episodes"] == 2 and results[0]["method"] == "rule"
    assert results[0]["vehicles_count"] == 6
    assert {"collisions", "successes", "mean_task_time_s", "invasive_actions"} <= set(results[0])
    assert "intersection (6 SVs) rule" in run.stdout


def test_every_collision_in_episodes_csv_says_with_whom_and_when(tmp_path):
    run = run_cli(
        "bida.evaluate",
        "method=random",
        "env=highway",
        "env.backend=torch",
        "eval.closed_loop=false",
        "env.vehicles_count=30",
        "eval.episodes=12",
        f"hydra.run.dir={tmp_path}",
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    crashed = [r for r in rows if r["outcome"] == "collision"]
    assert crashed  # random meta-actions in dense traffic
    for r in rows:
        classes = (r["collision_with"], r["collision_role"], r["collision_phase"])
        if r["outcome"] == "collision":
            assert r["collision_with"] in {"vehicle", "offroad"}
            assert r["collision_phase"] in {"lane_keeping", "lane_change"}
            assert (r["collision_role"] != "") == (r["collision_with"] == "vehicle")
        else:
            assert classes == ("", "", "")


def test_rule_driver_waits_for_a_pedestrian(empty_intersection):
    env = empty_intersection
    crosswalk = env.crosswalks[0]  # across the side road, in front of the ego
    walker = standing_pedestrian(env, crosswalk, along=crosswalk.road_from + 2.0)
    driver = RuleDriver()
    for _ in range(20):
        _, _, terminated, _, info = env.step(driver(env))
        assert not terminated
    assert env.vehicle.speed < 0.5 and not walker.hit
    walker.wait = 0.0
    walker.walking_speed = 3.0  # walks off; the ego goes on
    assert drive(env, driver)["success"]


@pytest.mark.parametrize("scenario", ["empty_highway", "empty_intersection"])
def test_rule_driver_completes_an_empty_scene(scenario, request):
    env = request.getfixturevalue(scenario)
    info = drive(env, RuleDriver())
    assert info["success"] and np.isfinite(info["task_time"])


@pytest.mark.parametrize(("method", "env"), [("sac", "highway"), ("bida", "highway")])
def test_networks_of_another_scenario_stop_the_run_with_one_line(method, env, smoke_run, tmp_path):
    # the smoke run trained on the T (3 actions); the highway has 5
    run = run_cli(
        "bida.evaluate",
        f"method={method}",
        f"checkpoint={smoke_run}",
        f"env={env}",
        "eval.episodes=1",
        "env.backend=torch",
        "eval.closed_loop=false",
        f"hydra.run.dir={tmp_path}",
        timeout=300,
    )
    assert run.returncode != 0
    assert "error: checkpoint:" in run.stderr and "env=intersection" in run.stderr
    assert not (tmp_path / "episodes.csv").exists()


@pytest.mark.parametrize("method", ["sac", "bida", "mcts"])
def test_evaluate_trained_networks_and_the_search_on_highway_env(method, smoke_run, tmp_path):
    run = run_cli(
        "bida.evaluate",
        f"method={method}",
        f"checkpoint={smoke_run}",
        "env=intersection",
        "env.vehicles_count=6",
        "eval.episodes=1",
        "eval.closed_loop=false",
        "env.duration=10",
        "search.simulations=32",
        "search.model=cv",
        f"hydra.run.dir={tmp_path}",
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results[0]["method"] == method and results[0]["episodes"] == 1
    assert results[0]["errors"] == 0


@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_batched_evaluation_runs_every_method(scenario, smoke_run):
    from bida.config import compose
    from bida.evaluate import run_batched_episodes

    base = [
        f"env={scenario}",
        "env.backend=torch",
        "eval.closed_loop=false",
        "eval.episodes=4",
        "eval.seed=7",
    ]
    base += ["env.vehicles_count=6", "search.simulations=32", "search.model=cv"]
    methods = ["mcts", "rule", "random"]
    if scenario == "intersection":  # the smoke networks are the T's (3 actions)
        methods += ["bida", "sac"]
    for method in methods:
        rows = run_batched_episodes(compose([*base, f"method={method}", f"checkpoint={smoke_run}"]))
        assert [r.seed for r in rows] == [7, 8, 9, 10]
        assert all(r.outcome != "error" and r.decisions >= 1 for r in rows), rows


@pytest.mark.parametrize("scenario", ["empty_highway", "empty_intersection"])
def test_direct_rule_driver_completes_an_empty_scene(scenario, request):
    from bida.baselines.rule import take_over

    env = request.getfixturevalue(scenario)
    take_over(env)
    info = drive(env, lambda env: 0)  # the meta-action is ignored
    assert info["success"] and not info["crashed"]


def test_direct_rule_driver_yields_to_priority_traffic(empty_intersection):
    from bida.baselines.rule import take_over
    from bida.envs.scenarios.traffic import YieldingVehicle
    from tests.helpers import put_on_lane

    env = empty_intersection
    route = env.junction.routes["eastbound"]
    lane = env.road.network.get_lane(route[0])
    put_on_lane(env, route[0], lane.length - 25.0, 12.0, cls=YieldingVehicle, route=list(route))
    take_over(env)
    yielded = False
    for _ in range(10):
        env.step(1)
        yielded |= bool(getattr(env.vehicle, "is_yielding", False))
    assert yielded  # highway-env's priority regulation makes the side-road ego give way


def test_evaluate_records_episodes_for_the_rerun_viewer(tmp_path):
    import re

    from tests.helpers import ENTITIES, rrd

    run = run_cli(
        "bida.evaluate",
        "method=mcts",
        "env=intersection",
        "env.vehicles_count=4",
        "eval.episodes=2",
        "record.enabled=true",
        "record.episodes=1",
        "env.duration=8",
        "search.simulations=16",
        "search.model=cv",
        f"hydra.run.dir={tmp_path}",
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    files = sorted((tmp_path / "recordings").glob("*.rrd"))
    assert [f.name for f in files] == ["intersection_4_mcts_seed0.rrd"]
    assert rrd("verify", str(files[0])).returncode == 0
    entities = set(re.findall(r"/[a-z_/]+", rrd("stats", str(files[0])).stdout))
    assert set(ENTITIES) <= entities, sorted(set(ENTITIES) - entities)


def test_a_resumed_evaluation_keeps_the_finished_episodes(tmp_path):
    args = ["method=rule", "env=highway", "env.vehicles_count=5", "eval.closed_loop=false"]
    first = run_cli("bida.evaluate", *args, "eval.episodes=2", f"hydra.run.dir={tmp_path}")
    assert first.returncode == 0, first.stderr
    path = tmp_path / "episodes.csv"
    rows = list(csv.DictReader(path.open()))
    rows[0]["episode_return"] = "123.0"  # a mark: kept, not recomputed
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    resumed = run_cli("bida.evaluate", *args, "eval.episodes=3", f"hydra.run.dir={tmp_path}")
    assert resumed.returncode == 0, resumed.stderr
    rows = list(csv.DictReader(path.open()))
    assert [int(r["seed"]) for r in rows] == [0, 1, 2]
    assert float(rows[0]["episode_return"]) == 123.0 and float(rows[2]["episode_return"]) != 123.0
    assert json.loads((tmp_path / "results.json").read_text())[0]["episodes"] == 3


def test_paired_seeds_give_every_method_the_same_initial_scenes():
    import torch

    from bida.config import compose
    from bida.deciders import make_batched_decider, make_decider
    from bida.envs.core.registry import make_world
    from bida.envs.make import make_scenario, scenario_params

    firsts, worlds = [], []
    for method in ("rule", "random", "mcts"):
        cfg = compose(["env=intersection", "env.vehicles_count=6", f"method={method}"])
        decide = make_decider(cfg)
        env = make_scenario(cfg)
        obs, _ = env.reset(seed=11)
        decide(env, obs)  # deciding reads the scene, it does not change it
        firsts.append(obs)
        params = scenario_params(cfg)
        world = make_world(params, 4, seed=cfg.eval.seed)
        make_batched_decider(cfg, world)(world, world.observe())
        worlds.append(world.observe())
    assert all(np.array_equal(firsts[0], obs) for obs in firsts[1:])
    assert all(torch.equal(worlds[0], obs) for obs in worlds[1:])


def test_an_episodes_search_decisions_do_not_depend_on_the_episodes_before_it():
    """A scene search seeds each root by the episode's seed and decision index: the same
    episode gives the same decisions and root visits alone and after another episode (as in
    a run, or a resumed one); seeded by the decisions made so far, they differed."""
    from bida.config import compose
    from bida.deciders import make_decider
    from bida.envs.make import make_scenario

    cfg = compose(["env=highway", "env.vehicles_count=10", "method=mcts"])

    def decisions(decide, seed: int) -> list:
        env = make_scenario(cfg)
        obs, _ = env.reset(seed=seed)
        made = []
        for _ in range(3):
            action = decide(env, obs)
            made.append((action, decide.last.tree.child_visits[0, 0].tolist()))
            obs, *_ = env.step(action)
        return made

    alone = decisions(make_decider(cfg), 5)
    decide = make_decider(cfg)
    decisions(decide, 3)
    assert decisions(decide, 5) == alone


def test_a_batched_episodes_search_decisions_do_not_depend_on_its_batch():
    """Scene i of a batched evaluation is episode eval.seed + i; its roots are seeded by that
    episode's seed and decision index, so episode 8 decides the same as the second of three
    scenes from seed 7 and alone (seeded by the scene's index in the batch, it did not)."""
    from bida.config import compose
    from bida.deciders import make_batched_decider
    from bida.envs.core.registry import seeded_world
    from bida.envs.make import scenario_params

    def batched(first: int, batch: int, index: int) -> list:
        cfg = compose(["env=highway", "env.vehicles_count=10", "method=mcts", f"eval.seed={first}"])
        world = seeded_world(scenario_params(cfg), first, batch)
        decide, made = make_batched_decider(cfg, world), []
        for _ in range(3):
            action = decide(world, world.observe())
            made.append(decide.last.tree.child_visits[index, 0].tolist())
            world.step(action)
        return made

    assert batched(7, 3, 1) == batched(8, 1, 0)


@pytest.mark.parametrize(
    ("cell", "method", "duration"), [("highway_20", "rule", 10), ("intersection_8", "bida", 25)]
)
def test_the_batched_closed_loop_plays_highway_envs_closed_loop(
    cell, method, duration, smoke_run, tmp_path
):
    # highway-env's scenes on the batched world, each ego through its own planner + MPC
    base = [f"method={method}", f"+eval/cell={cell}", f"checkpoint={smoke_run}", "eval.seed=100004"]
    base += ["eval.episodes=2", f"env.duration={duration}", "search.simulations=16"]
    rows = {}
    for backend in ("torch", "highway_env"):
        extra = ["eval.scenes=highway_env"] if backend == "torch" else []
        run = run_cli(
            "bida.evaluate",
            *base,
            *extra,
            f"env.backend={backend}",
            f"hydra.run.dir={tmp_path / backend}",
            timeout=600,
        )
        assert run.returncode == 0, run.stderr
        rows[backend] = list(csv.DictReader((tmp_path / backend / "episodes.csv").open()))
    for world, env in zip(rows["torch"], rows["highway_env"], strict=True):
        assert world["seed"] == env["seed"]
        for key in ("outcome", "decisions", "invasive_actions", "plans_comfort", "mpc_fallbacks"):
            assert world[key] == env[key], (key, world, env)
        for key in ("tracking_error_m", "min_distance", "mean_speed", "episode_return"):
            assert float(world[key]) == pytest.approx(float(env[key]), abs=1e-5), key
    errors = [float(r["tracking_error_m"]) for r in rows["torch"]]
    assert not np.isnan(errors).any() and max(errors) > 0  # driven by planner + MPC
    assert any(r["outcome"] != "timeout" for r in rows["torch"])
