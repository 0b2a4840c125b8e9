"""bida.compare: runs side by side, and a paired comparison on shared seeds."""

from __future__ import annotations

import csv

import pytest

from bida.compare import main, sign_test

COLUMNS = ["seed", "outcome", "task_time", "invasive_actions", "mean_tree_nodes"]


def write_run(path, outcomes: list[str], invasive: list[int]) -> None:
    path.mkdir(parents=True)
    with (path / "episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for seed, (outcome, count) in enumerate(zip(outcomes, invasive, strict=True)):
            writer.writerow([seed, outcome, 10.0 if outcome == "success" else "nan", count, ""])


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
    with pytest.raises(SystemExit):
        main([str(tmp_path / "a"), "--paired", "a", "c"])


def test_runs_linked_under_the_root_are_labelled_by_their_links(tmp_path, capsys):
    write_run(tmp_path / "elsewhere" / "run0", ["success", "collision"], [0, 1])
    (tmp_path / "table").mkdir()
    (tmp_path / "table" / "bida").symlink_to(tmp_path / "elsewhere" / "run0")
    root = tmp_path / "table"
    main(["--root", str(root), str(root / "bida")])
    assert "| bida | 2 | 1 [" in capsys.readouterr().out
