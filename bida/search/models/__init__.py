"""Transition models T(s, a) of eq. 13 (what the search expands nodes with), per scenario."""

from bida.search.models.highway import HighwayModel
from bida.search.models.intersection import IntersectionModel
from bida.search.models.protocol import Root, Step, TransitionModel

__all__ = ["HighwayModel", "IntersectionModel", "Root", "Step", "TransitionModel"]
