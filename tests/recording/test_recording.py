"""Rerun recordings of real closed-loop episodes with real search trees, and their figure."""

from __future__ import annotations

import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from bida.config import compose
from bida.envs.make import make_scenario
from bida.plot.decision import draw_decision
from bida.recording.episode import record_search_episode
from bida.recording.recorder import Recorder
from bida.view import viewer_command
from tests.helpers import ENTITIES, rrd

CONFIGS = {"highway": 5, "intersection": 3}  # vehicles
TRACKED = {
    "lateral_error": ("/tracking/lateral_error", "m"),
    "heading_error": ("/tracking/heading_error", "rad"),
    "solve_ms": ("/tracking/mpc_solve_ms", "ms"),
    "acceleration": ("/controls/acceleration", "m/s²"),
    "steering": ("/controls/steering", "rad"),
}
"""Per field of the trace: the entity of its time series and its unit."""
ROAD_USER = re.compile(r"/scene/(vehicles|pedestrians)/\d+")


@pytest.fixture(scope="module", params=sorted(CONFIGS))
def recorded(request, tmp_path_factory) -> tuple[str, Path, Recorder]:
    """A short recorded MCTS episode of each scenario, shared by this module's tests."""
    scenario = request.param
    path = tmp_path_factory.mktemp("recordings") / f"{scenario}.rrd"
    cfg = compose(
        [f"env={scenario}", f"env.vehicles_count={CONFIGS[scenario]}", "method=mcts"]
        + ["search.simulations=64", "search.parallel=4"]
    )
    return scenario, path, record_search_episode(cfg, path, decisions=3)


def read_back(path: Path) -> dict[str, list[dict]]:
    """The recording's rows by entity path, in time order, ``sim_time`` in ns."""
    rows: dict[str, list[dict]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        table = pa.Table.from_batches([chunk.to_record_batch()])
        if "sim_time" in table.column_names:
            at = table.column_names.index("sim_time")
            table = table.set_column(at, "sim_time", table.column(at).cast(pa.int64()))
        rows[chunk.entity_path].extend(table.to_pylist())
    for entity_rows in rows.values():
        entity_rows.sort(key=lambda row: row.get("sim_time") or 0)
    return dict(rows)


def time_series_views(path: Path) -> dict[str, str]:
    """The blueprint's time series views: name -> origin entity."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    fields: dict[str, dict] = defaultdict(dict)
    for chunk in reader.stream(store=store):
        for row in chunk.to_record_batch().to_pylist():
            fields[chunk.entity_path].update({k: v for k, v in row.items() if v is not None})
    views = {}
    for entity, view in fields.items():
        if view.get("ViewBlueprint:class_identifier") == ["TimeSeries"]:
            assert fields[f"{entity}/ViewContents"]["ViewContents:query"] == ["$origin/**"]
            (name,) = view["ViewBlueprint:display_name"]
            (origin,) = view["ViewBlueprint:space_origin"]
            views[name] = f"/{origin}"
    return views


def test_recorded_episode_verifies_and_holds_scene_tree_and_mpc(recorded, tmp_path):
    _, path, recorder = recorded
    verify = rrd("verify", str(path))
    assert verify.returncode == 0, verify.stderr
    walkers = "pedestrian" in recorder.decisions[0].users.kinds
    expected = [e for e in ENTITIES if walkers or e != "/scene/pedestrians"]
    entities = set(read_back(path))
    assert set(expected) <= entities, sorted(set(expected) - entities)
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


def test_recording_reads_back_road_user_histories_sample_columns_and_one_unit_per_view(recorded):
    scenario, path, recorder = recorded
    rows = read_back(path)
    # every road user on its own entity, with its history
    first = recorder.decisions[0].users
    groups = {"ego": "vehicles", "vehicle": "vehicles", "pedestrian": "pedestrians"}
    users = {f"/scene/{groups[k]}/{i}" for i, k in zip(first.ids, first.kinds, strict=True)}
    assert users == {e for e in rows if ROAD_USER.fullmatch(e)}
    assert len(set(first.kinds)) == (3 if scenario == "intersection" else 2)  # walkers on the T
    for entity in users:
        shown = {r["sim_time"] for r in rows[entity] if r.get("speed") is not None}
        assert len(shown) > 1, entity
    ego_times = [r["sim_time"] for r in rows["/scene/vehicles/0"]]
    # the lower level's series: one row per simulation step, its value at its time
    trace = recorder.env.vehicle.controller.lower.trace
    steps = [round(1e9 * t) for t in trace.column("t")]
    assert len(steps) > 1 and set(steps) <= set(ego_times)
    for field, (entity, _) in TRACKED.items():
        assert [r["sim_time"] for r in rows[entity]] == steps, entity
        assert [r["Scalars:scalars"] for r in rows[entity]] == [[v] for v in trace.column(field)]
    rewards = [e for e in rows if e.startswith("/reward/")]
    assert "/reward/total" in rewards
    for entity in rewards:
        times = [r["sim_time"] for r in rows[entity]]
        assert len(times) == len(recorder.decisions) == len(set(times)), entity
    # one unit per time series view, named in the view's name, every series in one view
    units = {entity: unit for entity, unit in TRACKED.values()} | dict.fromkeys(rewards, "-")
    assert {e for e, r in rows.items() if "Scalars:scalars" in r[0]} == set(units)
    covered: list[str] = []
    for name, origin in time_series_views(path).items():
        held = [e for e in units if e == origin or e.startswith(f"{origin}/")]
        (unit,) = {units[e] for e in held}
        assert name.endswith(f"[{unit}]"), (name, held)
        covered += held
    assert sorted(covered) == sorted(units)


def test_a_road_user_that_leaves_is_cleared_and_keeps_its_id_from_the_others(tmp_path):
    env = make_scenario(compose(["env=intersection", "env.vehicles_count=3"]))
    env.reset(seed=0)
    path = tmp_path / "leaves.rrd"
    recorder = Recorder(path, env)
    recorder.step(env)
    scene = env.unwrapped
    gone = scene.road_users()[0]
    scene.road.vehicles.remove(gone)
    idle = {name: a for a, name in scene.action_names.items()}["IDLE"]
    _, _, _, _, info = env.step(idle)
    recorder.step(env, info)
    later = recorder.users()
    recorder.close()
    env.close()
    assert later.ids.tolist() == [0, 2, 3, 4, 5]  # no id passes to another road user
    rows = read_back(path)
    before, after = rows["/scene/vehicles/1"]
    assert before["speed"] is not None and after["Clear:is_recursive"] == [False]
    assert [r["ids"] for r in rows["/scene/vehicles"]] == [[0, 1, 2, 3], [0, 2, 3]]
    assert [r["ids"] for r in rows["/scene/pedestrians"]] == [[4, 5], [4, 5]]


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
