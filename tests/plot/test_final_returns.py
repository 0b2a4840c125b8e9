"""The final greedy returns of a sweep's runs (issue 18's table) and the rule that picks the
networks BIDA uses."""

from __future__ import annotations

import csv

import pytest

from bida.config import compose
from bida.evaluate import evaluate
from bida.plot.final_returns import choose, greedy_return, medians, summarise
from tests.helpers import run_cli

SMALL_T = ["env=intersection", "env.vehicles_count=6"]


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """A short SAC run through the CLI, so that it has its ``.hydra/config.yaml``."""
    run = tmp_path_factory.mktemp("final") / "sac"
    done = run_cli(
        "bida.train",
        "algo=sac",
        "train=smoke",
        "train.steps=100",
        *SMALL_T,
        "logger.backend=none",
        f"hydra.run.dir={run}",
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return run


def row(scenario: str, algo: str, seed: int, final: float) -> dict:
    return {
        "scenario": scenario,
        "algo": algo,
        "seed": seed,
        "final_return": final,
        "wall_time_s": 100.0 + seed,
        "run": "-",
    }


def test_the_rule_takes_the_median_seed_of_the_algorithm_with_the_best_mean():
    rows = [row("highway", "sac", s, r) for s, r in enumerate([1.0, 5.0, 3.0, 9.0])]
    rows += [row("highway", "ppo", s, 4.0) for s in range(3)]  # mean 4 < SAC's 4.5
    rows += [row("intersection", "sac", s, r) for s, r in enumerate([0.0, 1.0])]
    rows += [row("intersection", "trpo", s, r) for s, r in enumerate([2.0, 8.0, 5.0])]
    picks = choose(rows)
    assert (picks["highway"]["algo"], picks["highway"]["seed"]) == ("sac", 2)  # 1 3 5 9: 3
    assert (picks["intersection"]["algo"], picks["intersection"]["seed"]) == ("trpo", 2)
    middle = medians(rows)
    assert middle[("highway", "ppo")]["seed"] == 1  # three ties, ordered by seed: the middle one
    assert middle[("intersection", "sac")]["seed"] == 0  # 0 1: the lower middle one
    assert middle[("highway", "sac")] is picks["highway"]
    table = {(e["scenario"], e["algo"]): e for e in summarise(rows)}
    assert table[("highway", "sac")]["mean"] == pytest.approx(4.5)
    assert table[("highway", "sac")]["low"] < 4.5 < table[("highway", "sac")]["high"]
    assert table[("highway", "sac")]["wall_time_s"] == pytest.approx(101.5)  # seeds 0-3


def test_the_final_return_is_the_greedy_policy_s_evaluation_return(sac_run, tmp_path):
    """The same greedy policy on the same batched-world scenes as ``bida.evaluate method=sac``
    at the decision level: the same mean return."""
    final = greedy_return(sac_run, scenes=6, seed=4000)
    cfg = compose(
        [
            "method=sac",
            f"checkpoint={sac_run}",
            *SMALL_T,
            "env.backend=torch",
            "eval.closed_loop=false",
            "eval.episodes=6",
            "eval.seed=4000",
            "eval.progress=false",
        ]
    )
    evaluate(cfg, tmp_path)
    with (tmp_path / "episodes.csv").open() as f:
        returns = [float(r["episode_return"]) for r in csv.DictReader(f)]
    assert len(returns) == 6
    assert final == pytest.approx(sum(returns) / 6, rel=1e-5)
    assert greedy_return(sac_run, scenes=6, seed=4000) == final


def test_plot_curves_writes_the_table_and_names_the_chosen_run(sac_run):
    plot = run_cli("bida.plot", "curves", str(sac_run.parent), "--final-scenes", "4")
    assert plot.returncode == 0, plot.stderr
    assert "median of intersection SAC: seed 0 (final return" in plot.stdout
    assert "chosen for intersection: SAC seed 0 (final return" in plot.stdout
    with (sac_run.parent / "final_returns.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["algo"], r["seed"]) for r in rows] == [("sac", "0")] and int(rows[0]["step"]) >= 100
    with (sac_run / "metrics.csv").open() as f:
        trained = float(list(csv.DictReader(f))[-1]["wall_time_s"])
    assert float(rows[0]["wall_time_s"]) == pytest.approx(trained) and trained > 0
