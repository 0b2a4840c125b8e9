"""Transition models T(s, a) of eq. 13 (what the search expands nodes with), per scenario."""

from __future__ import annotations

from bida.envs.core.registry import scenario_spec
from bida.envs.world.base import World
from bida.search.compiled import compile_model
from bida.search.config import Prediction
from bida.search.models.highway import HighwayModel
from bida.search.models.interactive import InteractiveHighwayModel, InteractiveIntersectionModel
from bida.search.models.intersection import IntersectionModel
from bida.search.models.protocol import Root, Step, TransitionModel

MODELS: dict[tuple[str, Prediction], type] = {
    ("highway", Prediction.cv): HighwayModel,
    ("intersection", Prediction.cv): IntersectionModel,
    ("highway", Prediction.interactive): InteractiveHighwayModel,
    ("intersection", Prediction.interactive): InteractiveIntersectionModel,
}
"""(scenario name (the registry's), prediction of the others) -> the transition model."""


def make_model(
    world: World,
    dt: float,
    prediction: Prediction = Prediction.cv,
    lane_change_braking: float | None = None,
    compiled: bool = False,
) -> TransitionModel:
    """The transition model of the scenario `world` simulates, at substep `dt` [s], with the
    others predicted by `prediction`; on the highway with a `lane_change_braking` [m/s^2],
    lane changes only where MOBIL's safety criterion with that b_safe admits them
    (:class:`HighwayModel`); `compiled`: its step and legal actions through torch.compile
    (``search.compile``)."""
    name = scenario_spec(world.p).name
    options = {"lane_change_braking": lane_change_braking} if name == "highway" else {}
    model = MODELS[name, prediction](world, dt=dt, **options)
    return compile_model(model) if compiled else model


__all__ = [
    "MODELS",
    "HighwayModel",
    "IntersectionModel",
    "InteractiveHighwayModel",
    "InteractiveIntersectionModel",
    "Root",
    "Step",
    "TransitionModel",
    "make_model",
]
