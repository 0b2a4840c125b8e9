"""Confidence intervals, the paper's Tables II-IV from evaluation runs, the paper preset."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from bida.config import CONF_DIR, compose
from bida.report import METHODS, PAPER, SCENARIOS, Cell, pool, render
from bida.stats import bootstrap_mean, normal_quantile, wilson, wilson_count
from tests.helpers import run_cli


# --- stats -----------------------------------------------------------------------------
def test_wilson_matches_hand_computed_and_published_values():
    z2 = normal_quantile(0.95) ** 2  # 1.959964^2
    assert wilson(0, 200) == (0.0, pytest.approx(z2 / (200 + z2)))  # 0.018845
    assert wilson(200, 200) == (pytest.approx(200 / (200 + z2)), 1.0)  # 0.981155
    assert wilson(10, 200) == (pytest.approx(0.027383, abs=1e-6), pytest.approx(0.089578, abs=1e-6))
    # Newcombe (1998), Stat. Med. 17, Table I: 1/10 -> 0.0179 to 0.4042
    low, high = wilson(1, 10)
    assert (round(low, 4), round(high, 4)) == (0.0179, 0.4042)
    assert wilson_count(10, 200) == pytest.approx((5.4765, 17.9156), abs=1e-3)
    with pytest.raises(ValueError):
        wilson(3, 2)


def test_bootstrap_of_a_constant_is_the_constant_and_narrows_with_n():
    assert bootstrap_mean(np.full(50, 6.5)) == (6.5, 6.5)
    rng = np.random.default_rng(1)
    widths = []
    for n in (20, 200, 2000):
        low, high = bootstrap_mean(rng.normal(7.0, 1.0, n), seed=3)
        assert low < 7.0 < high
        widths.append(high - low)
    assert widths[0] > widths[1] > widths[2]
    assert widths[1] == pytest.approx(2 * 1.96 / np.sqrt(200), rel=0.2)
    values = rng.normal(size=30)
    assert bootstrap_mean(values, seed=5) == bootstrap_mean(values, seed=5)


# --- report ------------------------------------------------------------------------------
FIELDS = [
    "method",
    "scenario",
    "vehicles_count",
    "seed",
    "outcome",
    "task_time",
    "invasive_actions",
]


def write_run(
    run_dir,
    scenario: str,
    vehicles: int,
    method: str,
    outcomes: list[str],
    time=6.0,
    extra: list[dict] | None = None,
):
    """An ``episodes.csv`` with one row per outcome (`extra`: more columns, per row)."""
    run_dir.mkdir(parents=True)
    extra = extra or [{} for _ in outcomes]
    with (run_dir / "episodes.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS + list(extra[0]))
        writer.writeheader()
        for seed, (outcome, more) in enumerate(zip(outcomes, extra, strict=True)):
            writer.writerow(
                dict(
                    method=method,
                    scenario=scenario,
                    vehicles_count=vehicles,
                    seed=seed,
                    outcome=outcome,
                    task_time=time + 0.1 * seed if outcome == "success" else "nan",
                    invasive_actions=seed % 2,
                    **more,
                )
            )


def test_cells_pool_runs_and_the_tables_carry_ours_and_the_papers(tmp_path):
    write_run(tmp_path / "a", "highway", 10, "bida", ["success"] * 8 + ["collision", "error"])
    write_run(tmp_path / "b", "highway", 10, "bida", ["success"] * 9 + ["collision"])
    summary = [
        dict(scenario="intersection", vehicles_count=6, method="rule", episodes=20, collisions=5,
             errors=0, invasive_actions=7)
    ]  # fmt: skip
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "results.json").write_text(json.dumps(summary))
    cells = pool(tmp_path)
    cell = cells[("highway", 10, "bida")]
    assert (cell.episodes, cell.errors, cell.valid, cell.collisions) == (20, 1, 19, 2)
    assert len(cell.task_times) == 17 and cell.invasive_actions == sum(
        s % 2 for s in [*range(9), *range(10)]
    )
    assert cells[("intersection", 6, "rule")].collisions == 5
    text = render(cells, paper=True)
    low, high = wilson_count(2, 19)
    assert f"| Multi-lane highway | 10 | 2 [{low:.1f}, {high:.1f}] | 0 |" in text
    assert "| Unsignalized T-intersection | 6 |" in text and "| 5 [" in text
    assert "10 SVs BIDA 19/20, 1 errors" in text
    for title in ("Table II", "Table III", "Table IV"):
        assert title in text
    assert "paper" not in render(cells, paper=False).split("### Table II")[1]


def test_the_papers_tables_are_transcribed_whole():
    for table in PAPER.values():
        assert set(table) == {(s, n) for s, (_, ns) in SCENARIOS.items() for n in ns}
        assert all(len(row) == len(METHODS) for row in table.values())
    assert PAPER["collisions"][("intersection", 10)] == (4, 18, 24, 29)
    assert PAPER["task_time"][("highway", 20)] == (6.29, 6.89, 6.39, 6.72)


def test_report_cli_writes_tables_md(tmp_path):
    write_run(tmp_path / "x", "intersection", 8, "mcts", ["success", "timeout", "collision"])
    run = run_cli("bida.report", str(tmp_path), "--paper-figures", timeout=120)
    assert run.returncode == 0, run.stderr
    assert "| 8 |" in (tmp_path / "tables.md").read_text()
    missing = run_cli("bida.report", str(tmp_path / "none"), timeout=60)
    assert missing.returncode == 2 and "no directory" in missing.stderr


def test_empty_cell_is_a_dash():
    assert "| - |" in render({("highway", 10, "bida"): Cell()}, paper=False)


# --- the paper's evaluation preset ---------------------------------------------------------
CELLS = {"highway": (10, 20, 30), "intersection": (6, 8, 10)}


@pytest.mark.parametrize("scenario", sorted(CELLS))
def test_paper_preset_composes_every_cell(scenario):
    for vehicles in CELLS[scenario]:
        cfg = compose(["+eval=paper", f"+eval/cell={scenario}_{vehicles}", "method=mcts"])
        assert (cfg.env.name, cfg.env.vehicles_count, cfg.eval.episodes) == (
            scenario,
            vehicles,
            200,
        )


def test_paper_preset_sweeps_the_papers_cells_and_methods():
    params = OmegaConf.load(CONF_DIR / "eval" / "paper.yaml").hydra.sweeper.params
    cells = params["+eval/cell"].split(",")
    assert sorted(cells) == sorted(f"{s}_{n}" for s, ns in CELLS.items() for n in ns)
    assert sorted(params.method.split(",")) == sorted(METHODS)


def test_paper_sweep_runs_and_reports(tmp_path):
    run = run_cli(
        "bida.evaluate",
        "-m",
        "+eval=paper",
        "+eval/cell=highway_10,intersection_6",
        "method=random",
        "eval.episodes=2",
        "eval.closed_loop=false",
        "env.duration=1",
        f"hydra.sweep.dir={tmp_path}",
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert {p.parent.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("results.json")} == {
        "highway_10/random",
        "intersection_6/random",
    }
    report = run_cli("bida.report", str(tmp_path), timeout=120)
    assert report.returncode == 0, report.stderr
    assert "highway 10 SVs random" in (tmp_path / "tables.md").read_text()


def test_collisions_are_broken_down_by_partner_and_phase(tmp_path):
    classes = [
        ("vehicle", "priority", "arc"),
        ("pedestrian", "pedestrian:west", "exit"),
        ("vehicle", "priority", "at_line"),
        ("", "", ""),  # a success
    ]
    columns = ["collision_with", "collision_role", "collision_phase"]
    outcomes = ["collision" if c[0] else "success" for c in classes]
    extra = [dict(zip(columns, c, strict=True)) for c in classes]
    write_run(tmp_path / "t", "intersection", 8, "bida", outcomes, extra=extra)
    write_run(tmp_path / "old", "intersection", 8, "rule", ["collision", "success"])
    text = render(pool(tmp_path), paper=False)
    assert (
        "- intersection 8 SVs, BIDA (3): vehicle:priority 2, pedestrian:west 1; "
        "phases: arc 1, exit 1, at_line 1" in text
    )
    assert "- intersection 8 SVs, MOBIL/IDM (1): unclassified 1; phases: unclassified 1" in text


def test_the_lower_levels_fallbacks_are_counted_per_cell(tmp_path):
    closed = [
        {"tracking_error_m": 0.01, "plans_comfort": 2, "plans_emergency": 0, "mpc_fallbacks": 3},
        {"tracking_error_m": 0.02, "plans_comfort": 1, "plans_emergency": 1, "mpc_fallbacks": 0},
    ]
    write_run(tmp_path / "c", "highway", 20, "bida", ["success", "no_feasible_plan"], extra=closed)
    direct = [{"tracking_error_m": "nan", "plans_comfort": 0, "plans_emergency": 0}]
    write_run(tmp_path / "d", "highway", 20, "rule", ["success"], extra=direct)
    text = render(pool(tmp_path), paper=False)
    assert (
        "- highway 20 SVs, BIDA (2 episodes): no feasible plan 1; fallback plans: comfort 3, "
        "emergency 1; MPC fallback steps 3" in text
    )
    assert "highway 20 SVs, MOBIL/IDM" not in text.split("### Lower level")[1]
