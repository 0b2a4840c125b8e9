"""Hydra multirun over seeds (basic and submitit_local launchers) and Fig. 3 from the sweep."""

from __future__ import annotations

import csv
import subprocess

import pytest

from bida.plot.curves import bootstrap_band, reward_curves
from tests.helpers import run_cli

SMOKE = ["train=smoke", "train.steps=100", "env.vehicles_count=6", "env=intersection"]


def multirun(tmp_path, *extra: str) -> subprocess.CompletedProcess:
    return run_cli(
        "bida.train",
        "-m",
        "algo=ppo",
        "seed=0,1",
        *SMOKE,
        *extra,
        f"hydra.sweep.dir={tmp_path}",
        timeout=600,
    )


def test_seed_sweep_and_reward_curves(tmp_path):
    run = multirun(tmp_path)
    assert run.returncode == 0, run.stderr
    jobs = sorted(p.parent.parent for p in tmp_path.rglob("checkpoints/last.pt"))
    assert len(jobs) == 2 and all((j / ".hydra" / "config.yaml").exists() for j in jobs)
    plot = run_cli("bida.plot", "curves", str(tmp_path), timeout=120)
    assert plot.returncode == 0, plot.stderr
    assert (tmp_path / "curves.png").stat().st_size > 0
    with (tmp_path / "curves.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["algo"] for r in rows} == {"ppo"} and {r["seeds"] for r in rows} == {"2"}
    assert all(float(r["low"]) <= float(r["mean"]) <= float(r["high"]) for r in rows)
    assert rows == [{k: str(v) for k, v in r.items()} for r in reward_curves(tmp_path)]
    # the sweep's two job folders side by side: a curve each, one seed each, and their mean
    # is the sweep's curve
    plot = run_cli(
        "bida.plot", "curves", str(tmp_path), "--by-folder", "--final-scenes", "0", timeout=120
    )
    assert plot.returncode == 0, plot.stderr
    folders = sorted(p.name for p in jobs)
    assert [f"intersection ppo {f}: 1 seeds" in plot.stdout for f in folders] == [True, True]
    with (tmp_path / "curves.csv").open() as f:
        apart = list(csv.DictReader(f))
    assert sorted({r["group"] for r in apart}) == folders and {r["seeds"] for r in apart} == {"1"}
    each = [[float(r["mean"]) for r in apart if r["group"] == f] for f in folders]
    together = [float(r["mean"]) for r in rows]
    assert each[0] != each[1]
    assert [(a + b) / 2 for a, b in zip(*each, strict=True)] == pytest.approx(together)


def test_submitit_local_launcher(tmp_path):
    run = multirun(tmp_path, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10")
    assert run.returncode == 0, run.stderr
    assert len(list(tmp_path.rglob("checkpoints/last.pt"))) == 2


def test_bootstrap_band_brackets_the_mean():
    import numpy as np

    values = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]])
    low, high = bootstrap_band(values, level=0.9)
    assert (low <= values.mean(0)).all() and (high >= values.mean(0)).all()
    assert low[0] >= 0.0 and high[0] <= 4.0 and high[0] - low[0] > 0.5
    same_low, same_high = bootstrap_band(values[:1])
    assert same_low.tolist() == same_high.tolist() == [0.0, 1.0]
    with pytest.raises(ValueError):
        bootstrap_band(np.zeros((0, 2)))
