"""Which edge each walker of a wave follows from its node: BIDA's PUCT score (eq. 10-11) or
UCB1 (mcts), with virtual visits among the walkers that meet at a node.

Every function works on rows of edges ``[..., A]``, with Q as the search gives it (min-max
normalised over the root's tree with ``normalize_q``, MuZero's rule, so that ``c`` does not
depend on the reward scale).

Virtual visits (WU-UCT's "unobserved samples", Liu et al. 2020): the ``k`` walkers of a wave at
one node are ranked by walker index; an edge that ``j`` earlier walkers took counts ``j`` more
visits in the exploration term, its Q unchanged, and the walker of rank ``r`` takes the ``r``-th
best (j, edge) slot of the node; an edge has no more slots than walkers its subtree can take in
the wave (one per open unexpanded edge in it), so walkers spill over to the next best edges
rather than crowd into a fresh node and stop there. This is the sequential rule computed at
once, with every walker seeing the node's visit total the last of them would (its visits + k -
1). A virtual *loss*
(pending visits returning the lowest value) was rejected: it drives the walkers off the best
edges, whose Q it lowers most, and the visit counts then no longer follow the values. One walker
per wave is plain PUCT / UCB1. An edge not expanded yet takes one walker at most (the node it
creates is one simulation), and no walker enters a solved subtree (its value is known).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor


def puct_scores(q: Tensor, visits: Tensor, prior: Tensor, c: float, total: Tensor) -> Tensor:
    """Eq. 10-11: ``Q + c pi U``, ``U = sqrt(log(1 + sum_a N) / (N + 1))`` (`total` is
    ``sum_a N``). Unvisited edges carry the Q the caller gives them (first-play value)."""
    return q + c * prior * torch.sqrt(torch.log1p(total) / (visits + 1.0))


def ucb1_scores(q: Tensor, visits: Tensor, prior: Tensor, c: float, total: Tensor) -> Tensor:
    """UCB1, ``Q + c sqrt(log(sum_a N) / N)``; unvisited edges score +inf (each is tried once,
    in the order :func:`select` breaks ties). `prior` is unused (uniform)."""
    bonus = c * torch.sqrt(torch.log(total.clamp(min=1.0)) / visits.clamp(min=1.0))
    return torch.where(visits > 0, q + bonus, torch.full_like(q, float("inf")))


def edge_capacity(
    open_edges: Tensor, unexpanded: Tensor, children: Tensor, depth: int, most: int
) -> Tensor:
    """How many walkers of a wave each edge ``[B, N, A]`` can take: an open (`open_edges`)
    `unexpanded` one takes one (the walker that expands it), an open expanded one as many as its
    child's subtree (its open unexpanded edges, and so on down; at most `most`), a closed one
    none. The trees are at most `depth` deep."""
    fresh = (open_edges & unexpanded).to(torch.long)
    through = open_edges & ~unexpanded
    child = children.clamp(min=0)
    capacity = fresh
    for _ in range(depth):
        below = at_children(capacity.sum(-1).clamp(max=most), child)  # each child's subtree
        capacity = torch.where(through, below, fresh)
    return capacity


def at_children(node_values: Tensor, children: Tensor) -> Tensor:
    """``node_values[b, children[b, n, a]]`` ``[B, N, A]`` of node values ``[B, N']`` (indices
    >= 0): one gather, several times faster on the CPU than advanced indexing at many roots."""
    return node_values.gather(1, children.reshape(children.shape[0], -1)).view(children.shape)


def first_play_q(
    q: Tensor, visits: Tensor, value: Tensor, offset: Tensor | None, scale: Tensor | None
) -> Tensor:
    """Edge rows' Q ``[..., A]`` with unvisited edges at their node's `value` ``[...]``
    (first-play value), min-max normalised by `offset` and `scale` where given."""
    q = torch.where(visits > 0, q, value[..., None])
    return q if scale is None else ((q - offset) * scale).clamp(0.0, 1.0)


Score = Callable[[Tensor, Tensor, Tensor, float, Tensor], Tensor]
"""(q, visits, prior, c, total visits) -> edge scores; `q` and `prior` ``[..., 1, A]`` broadcast
over the virtual-visit slots of `visits` ``[..., S, A]``."""


def select(
    score: Score,
    q: Tensor,
    visits: Tensor,
    prior: Tensor,
    c: float,
    rank: Tensor,
    count: Tensor,
    slots: int,
    capacity: Tensor,
) -> tuple[Tensor, Tensor]:
    """The actions ``[..., R]`` of walkers at nodes with edge rows `q`, `visits`, `prior`
    ``[..., A]``, and whether each walker found one: the slots of ranks `rank` ``[..., R]``
    among the ``slots x A`` (virtual visits, edge) slots (`slots` at least the walkers at the
    node, `count` ``[...]``). An edge has as many slots as its `capacity` ``[..., A]``, the
    walkers its subtree can take in this wave (:func:`edge_capacity`): none into a solved
    subtree, one for an unexpanded edge (two walkers never expand the same edge), so a walker
    only stops for want of a slot where the node's whole subtree is taken. Ties go to the
    larger prior, then fewer virtual visits, then the lower action (deterministic: a search is
    reproducible, batched equals single-root)."""
    j = torch.arange(slots, dtype=q.dtype, device=q.device)[:, None]
    n = visits[..., None, :] + j
    total = (visits.sum(-1) + count - 1)[..., None, None]
    scores = score(q[..., None, :], n, prior[..., None, :], c, total)  # broadcast over slots
    open_slot = j < capacity[..., None, :]
    scores = torch.where(open_slot, scores, -torch.inf).flatten(-2)
    ties = prior[..., None, :].expand_as(n).flatten(-2)
    order = ties.sort(dim=-1, descending=True, stable=True).indices
    ranked = scores.gather(-1, order).sort(dim=-1, descending=True, stable=True).indices
    order = order.gather(-1, ranked)
    chosen = order.gather(-1, rank)
    found = scores.gather(-1, chosen) > float("-inf")
    return chosen % q.shape[-1], found
