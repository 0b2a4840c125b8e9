"""Transition models T(s, a) of eq. 13 (what the search expands nodes with), per scenario."""

from __future__ import annotations

from bida.envs.core.registry import scenario_spec
from bida.envs.world.base import World
from bida.search.models.highway import HighwayModel
from bida.search.models.intersection import IntersectionModel
from bida.search.models.protocol import Root, Step, TransitionModel

MODELS: dict[str, type] = {"highway": HighwayModel, "intersection": IntersectionModel}
"""Scenario name (the registry's) -> its transition model."""


def make_model(world: World, dt: float) -> TransitionModel:
    """The transition model of the scenario `world` simulates, at substep `dt` [s]."""
    return MODELS[scenario_spec(world.p).name](world, dt=dt)


__all__ = [
    "MODELS",
    "HighwayModel",
    "IntersectionModel",
    "Root",
    "Step",
    "TransitionModel",
    "make_model",
]
