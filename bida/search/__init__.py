"""BIDA's upper level: the batched tree search (PUCT with policy prior and value network) and
the plain-MCTS baseline, over a transition model of the scene."""

from bida.search.config import SearchConfig
from bida.search.models import (
    HighwayModel,
    IntersectionModel,
    Root,
    Step,
    TransitionModel,
    make_model,
)
from bida.search.module import ROOT_SEED_KEY, SearchPolicy
from bida.search.policies import Policy, make_policy, module_prior, module_value
from bida.search.search import SearchResult, decide, search
from bida.search.tree import Tree

__all__ = [
    "ROOT_SEED_KEY",
    "HighwayModel",
    "IntersectionModel",
    "Policy",
    "Root",
    "SearchConfig",
    "SearchPolicy",
    "SearchResult",
    "Step",
    "Tree",
    "TransitionModel",
    "decide",
    "make_model",
    "make_policy",
    "module_prior",
    "module_value",
    "search",
]
