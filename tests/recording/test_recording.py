"""Rerun recordings of real closed-loop episodes with real search trees, and their figure."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from bida.config import compose
from bida.plot.decision import draw_decision
from bida.recording.episode import record_search_episode
from bida.view import viewer_command
from tests.helpers import ENTITIES, rrd

CONFIGS = {"highway": 5, "intersection": 3}  # vehicles


@pytest.mark.parametrize("scenario", sorted(CONFIGS))
def test_recorded_episode_verifies_and_holds_scene_tree_and_mpc(scenario, tmp_path):
    path = tmp_path / f"{scenario}.rrd"
    cfg = compose(
        [f"env={scenario}", f"env.vehicles_count={CONFIGS[scenario]}", "method=mcts"]
        + ["search.simulations=64", "search.parallel=4"]
    )
    recorder = record_search_episode(cfg, path, decisions=3)
    verify = rrd("verify", str(path))
    assert verify.returncode == 0, verify.stderr
    stats = rrd("stats", str(path))
    assert stats.returncode == 0, stats.stderr
    entities = set(re.findall(r"/[a-z_/]+", stats.stdout))  # "Num chunks per entity"
    assert set(ENTITIES) <= entities, sorted(set(ENTITIES) - entities)
    assert len(recorder.decisions) == 3
    snapshot = recorder.decisions[0]
    assert snapshot.plan is not None and snapshot.users.kinds[0] == "ego"
    tree = snapshot.tree
    assert tree.parents[0] == -1 and tree.positions[0, 0] == 0 and tree.chosen.sum() == 1
    depth_one = np.flatnonzero(tree.parents == 0)  # in creation order, not action order
    by_action = depth_one[np.argsort(tree.actions[depth_one])]
    assert np.all(np.diff(tree.positions[by_action, 1]) > 0)  # siblings ordered by action
    png = tmp_path / "decision.png"
    draw_decision(snapshot, png)
    assert png.stat().st_size > 10_000


def test_view_rejects_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recording"):
        viewer_command(tmp_path / "missing.rrd")
    run = subprocess.run(
        [sys.executable, "-m", "bida.view", str(tmp_path / "missing.rrd")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert run.returncode == 2 and "no recording" in run.stderr
