"""Which edge a simulation follows from a node: BIDA's PUCT score (eq. 10-11) or UCB1 (mcts).

Every function works on one row of edges per root, ``[B, A]``, with Q as the search gives it
(min-max normalised over the root's tree with ``normalize_q``, MuZero's rule, so that ``c`` does
not depend on the reward scale).
"""

from __future__ import annotations

import torch
from torch import Tensor


def puct_scores(q: Tensor, visits: Tensor, prior: Tensor, c: float) -> Tensor:
    """Eq. 10-11: ``Q + c pi U``, ``U = sqrt(log(1 + sum_a N) / (N + 1))``. Unvisited edges
    carry the Q the caller gives them (the node's own value estimate: first-play value)."""
    total = visits.sum(-1, keepdim=True)
    return q + c * prior * torch.sqrt(torch.log1p(total) / (visits + 1.0))


def ucb1_scores(q: Tensor, visits: Tensor, prior: Tensor, c: float) -> Tensor:
    """UCB1, ``Q + c sqrt(log(sum_a N) / N)``; unvisited edges score +inf (each is tried once,
    in the order :func:`select` breaks ties). `prior` is unused (uniform)."""
    total = visits.sum(-1, keepdim=True)
    bonus = c * torch.sqrt(torch.log(total.clamp(min=1.0)) / visits.clamp(min=1.0))
    return torch.where(visits > 0, q + bonus, torch.full_like(q, float("inf")))


SCORES = {"bida": puct_scores, "mcts": ucb1_scores}


def select(scores: Tensor, prior: Tensor) -> Tensor:
    """The best-scoring action ``[B]``; ties go to the larger prior, then the lower index
    (deterministic, so a search is reproducible and batched equals single-root)."""
    best = scores == scores.amax(-1, keepdim=True)
    return torch.where(best, prior, torch.full_like(prior, -1.0)).argmax(-1)
