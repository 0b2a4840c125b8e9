"""bida.compare: runs side by side, and a paired comparison on shared seeds."""

from __future__ import annotations

import csv

import pytest

from bida.compare import main, sign_test

COLUMNS = ["seed", "outcome", "task_time", "invasive_actions", "mean_tree_nodes"]


def write_run(path, outcomes: list[str], invasive: list[int], tracking=None) -> None:
    path.mkdir(parents=True)
    tracking = ["nan"] * len(outcomes) if tracking is None else tracking
    with (path / "episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([*COLUMNS, "tracking_error_m"])
        for seed, (outcome, count, error) in enumerate(
            zip(outcomes, invasive, tracking, strict=True)
        ):
            time = 10.0 if outcome == "success" else "nan"
            writer.writerow([seed, outcome, time, count, "", error])


def test_the_sign_test_is_exact():
    assert sign_test(0, 6) == pytest.approx(2 / 64)
    assert sign_test(3, 3) == 1.0
    assert sign_test(0, 0) == 1.0


def test_paired_comparison_counts_the_seeds_where_only_one_run_collided(tmp_path, capsys):
    write_run(tmp_path / "a", ["success"] * 7 + ["collision"], [0, 0, 0, 1, 0, 0, 0, 0])
    write_run(tmp_path / "b", ["collision"] * 7 + ["success"], [2, 2, 2, 2, 2, 2, 2, 2])
    main([str(tmp_path / "a"), str(tmp_path / "b"), "--paired", "a", "b"])
    out = capsys.readouterr().out
    assert "| a | 8 | 7 [" in out and "| b | 8 | 1 [" in out
    assert "successes 7 vs 1, paired difference +75.0 points [" in out
    assert "only a succeeded on 7 seeds; its task times [s]: 10.00, 10.00" in out
    assert "only b succeeded on 1 seeds; its task times [s]: 10.00" in out
    assert "task time on the" not in out  # no seed where both succeeded
    assert "only a collided on 1 seeds, only b on 7 (sign test p = 0.0703)" in out
    assert "paired difference -1.88" in out
    assert "the same outcome on 0 of 8 seeds" in out
    assert "tracking error" not in out  # neither ran closed loop
    with pytest.raises(SystemExit):
        main([str(tmp_path / "a"), "--paired", "a", "c"])


def test_paired_closed_loop_runs_compare_their_tracking_errors(tmp_path, capsys):
    outcomes = ["success", "timeout", "collision", "success"]
    write_run(tmp_path / "a", outcomes, [0] * 4, [0.004, 0.010, 0.002, "nan"])
    write_run(tmp_path / "b", outcomes[:3] + ["timeout"], [0] * 4, [0.004, 0.013, 0.003, 0.001])
    main([str(tmp_path / "a"), str(tmp_path / "b"), "--paired", "a", "b"])
    out = capsys.readouterr().out
    assert "the same outcome on 3 of 4 seeds" in out
    assert "on the 3 seeds both ran closed loop [mm]: 5.33 vs 6.67" in out
    assert "|a - b| median 1, max 3" in out


def test_runs_linked_under_the_root_are_labelled_by_their_links(tmp_path, capsys):
    write_run(tmp_path / "elsewhere" / "run0", ["success", "collision"], [0, 1])
    (tmp_path / "table").mkdir()
    (tmp_path / "table" / "bida").symlink_to(tmp_path / "elsewhere" / "run0")
    root = tmp_path / "table"
    main(["--root", str(root), str(root / "bida")])
    assert "| bida | 2 | 1 [" in capsys.readouterr().out
