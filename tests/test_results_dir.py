"""An evaluation's run dir: rows keyed on the config, never lost, one writer at a time."""

from __future__ import annotations

import csv
import json

from bida.config import compose
from bida.evaluate import EpisodeResult, row_key
from bida.results_dir import open_results_dir
from tests.helpers import run_cli

QUICK = ["env=highway", "env.vehicles_count=5", "eval.closed_loop=false", "eval.progress=false"]


def evaluate(run_dir, *args: str):
    return run_cli("bida.evaluate", *QUICK, *args, f"hydra.run.dir={run_dir}", timeout=300)


def rows(run_dir) -> list[tuple[str, int]]:
    with (run_dir / "episodes.csv").open() as f:
        return [(r["method"], int(r["seed"])) for r in csv.DictReader(f)]


def test_other_methods_and_seeds_survive_a_later_run(tmp_path):
    assert evaluate(tmp_path, "method=rule", "eval.episodes=3").returncode == 0
    assert evaluate(tmp_path, "method=random", "eval.episodes=1").returncode == 0
    again = evaluate(tmp_path, "method=rule", "eval.episodes=1", "eval.resume=false")
    assert again.returncode == 0, again.stderr
    assert rows(tmp_path) == [("random", 0), ("rule", 0), ("rule", 1), ("rule", 2)]
    summaries = json.loads((tmp_path / "results.json").read_text())
    assert {(s["method"], s["episodes"]) for s in summaries} == {("random", 1), ("rule", 3)}


def test_a_rerun_with_other_settings_stops_naming_the_keys(tmp_path):
    assert evaluate(tmp_path, "method=rule", "eval.episodes=2").returncode == 0
    before = (tmp_path / "episodes.csv").read_bytes()
    changed = evaluate(tmp_path, "method=rule", "eval.episodes=2", "reward.safety=0.5")
    assert changed.returncode == 2
    lines = changed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: reward.safety:"), changed.stderr
    assert "0.2 there, 0.5 now" in lines[0]
    assert (tmp_path / "episodes.csv").read_bytes() == before
    other_backend = evaluate(
        tmp_path, "method=rule", "eval.episodes=2", "env.backend=torch", "eval.closed_loop=false"
    )
    assert other_backend.returncode == 2 and "env.backend" in other_backend.stderr


def test_a_second_writer_is_refused_while_the_first_holds_the_dir(tmp_path):
    cfg = compose(QUICK)
    with open_results_dir(tmp_path, cfg, EpisodeResult, row_key):
        second = evaluate(tmp_path, "method=rule", "eval.episodes=1")
        assert second.returncode == 2
        assert "in use by another evaluation" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "episodes.csv").exists()
    after = evaluate(tmp_path, "method=rule", "eval.episodes=1")
    assert after.returncode == 0, after.stderr
    assert rows(tmp_path) == [("rule", 0)]
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))


def test_an_episodes_file_that_is_not_ours_is_an_error_not_data(tmp_path):
    assert evaluate(tmp_path, "method=rule", "eval.episodes=1").returncode == 0
    (tmp_path / "episodes.csv").write_text("method,seed\nrule,zero\n")
    run = evaluate(tmp_path, "method=rule", "eval.episodes=1")
    assert run.returncode == 2 and "is not a bida episodes file" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_atomic_writes_get_the_mode_open_would_give(tmp_path):
    from bida.files import UMASK, atomic_write

    target = tmp_path / "file.txt"
    atomic_write(target, lambda f: f.write("x"))
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert target.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777 == 0o666 & ~UMASK
