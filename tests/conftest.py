"""Shared fixtures: real scenarios, built small, and a trained network pair (session-wide)."""

from __future__ import annotations

import pytest

from bida.config import compose
from bida.envs.scenarios.highway import HighwayScenario
from bida.envs.scenarios.intersection import IntersectionScenario
from bida.train import train


@pytest.fixture
def empty_highway() -> HighwayScenario:
    """The highway with no traffic, ego on lane 2 at 90 km/h (a target speed), target lane 3."""
    env = HighwayScenario(config={"vehicles_count": 0, "ego_speed_kmh": 90.0})
    env.reset(seed=0)
    return env


@pytest.fixture
def empty_intersection() -> IntersectionScenario:
    env = IntersectionScenario(config={"vehicles_count": 0, "pedestrians_per_crosswalk": 0})
    env.reset(seed=0)
    return env


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    """A few hundred SAC steps on the batched T: networks for ``bida`` and ``sac``."""
    run_dir = tmp_path_factory.mktemp("smoke") / "run"
    overrides = ["algo=sac", "train=smoke", "train.steps=50", "env=intersection"]
    train(compose([*overrides, "env.backend=torch"], "training"), run_dir)
    return run_dir
