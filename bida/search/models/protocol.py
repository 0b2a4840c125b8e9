"""What the search asks of a transition model T(s, a) (eq. 13), and what one call returns.

A search holds ``B`` roots. What does not change below a root (the road users other than the
ego, the task) is its *context*, a ``[B]`` TensorDict given once; a tree node stores only its
*state* (the ego and the time). The model steps states ``[B, W]``, ``W`` of them per root at once
(the walkers of one wave of simulations), with the context of their root broadcast over ``W``.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from tensordict import TensorDict
from torch import Tensor


class Root(NamedTuple):
    """The roots of one search: their context and their node states, both ``[B]``."""

    context: TensorDict
    state: TensorDict


class Step(NamedTuple):
    """One decision of a model from states ``[B, W]``."""

    state: TensorDict  # [B, W]
    reward: Tensor  # [B, W]
    terminal: Tensor  # [B, W] bool
    observation: Tensor  # [B, W, ...]


class TransitionModel(Protocol):
    """What :func:`bida.search.search` needs of a model. `step` must not modify its inputs."""

    n_actions: int
    idle: int
    """the action that keeps the ego's targets (IDLE)"""

    def root(self, *args, **kwargs) -> Root: ...

    def observe(self, context: TensorDict, state: TensorDict) -> Tensor: ...

    def step(self, context: TensorDict, state: TensorDict, action: Tensor) -> Step: ...

    def legal(self, context: TensorDict, state: TensorDict) -> Tensor:
        """Actions ``[B, W, A]`` worth a node from states ``[B, W]`` below roots of `context`
        ``[B]``: one of each group that would lead to the same state (e.g. a lane change off
        the road is IDLE again), less those the model rules out (see its own ``legal``)."""
        ...
