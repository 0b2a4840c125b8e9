"""Gumbel MuZero's root and interior rules (Danihelka et al., ICLR 2022; mctx's
``gumbel_muzero_policy``), batched over roots and over the walkers of a wave.

* Root: sample ``m`` actions without replacement by Gumbel-top-k on the prior's logits, then
  spend the simulations by sequential halving: in each phase every action still standing gets
  the same number of visits, and the better half by ``g + logits + sigma(completed Q)`` goes
  on. The walkers of a wave take their root actions one after another (a virtual visit each).
  The decision is the best by the same score among the actions that lasted, so a prior that is
  wrong about an action whose simulations say otherwise is overruled.
* Interior: deterministic, ``argmax softmax(logits + sigma(completed Q)) - N / (1 + sum N)``.
* Completed Q: visited edges keep their Q, unvisited ones take the node's mixed value
  (its evaluation and the prior-weighted Q of the visited edges); min-max rescaled per node and
  scaled by ``(maxvisit_init + max N) * value_scale``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

LOW_LOGIT = -1e9


@dataclass(frozen=True)
class GumbelSettings:
    """The root's constants (see :class:`~bida.search.config.SearchConfig`)."""

    considered: int
    scale: float
    maxvisit_init: float
    value_scale: float
    prior_mix: float


def halving_plan(considered: int, simulations: int) -> list[int]:
    """How many root actions still stand at each simulation: sequential halving of
    `considered` actions within `simulations`, each phase giving every standing action
    ``simulations / (log2(considered) * standing)`` visits (mctx's schedule), down to 2."""
    if considered <= 1:
        return [1] * simulations
    log2 = math.ceil(math.log2(considered))
    plan: list[int] = []
    standing = considered
    while len(plan) < simulations:
        plan += [standing] * (max(1, simulations // (log2 * standing)) * standing)
        standing = max(2, standing // 2)
    return plan[:simulations]


def logits_of(prior: Tensor) -> Tensor:
    """Log-probabilities of a prior, shifted so the largest is 0 (floored at LOW_LOGIT)."""
    logits = torch.log(prior.clamp(min=1e-30))
    return (logits - logits.amax(-1, keepdim=True)).clamp(min=LOW_LOGIT)


def completed_q(
    q: Tensor, visits: Tensor, prior: Tensor, raw_value: Tensor, settings: GumbelSettings
) -> Tensor:
    """sigma(completed Q) of edge rows ``[..., A]`` (`raw_value` ``[...]``: the node's own
    evaluation)."""
    visited = visits > 0
    total = visits.sum(-1)
    probs = prior.clamp(min=torch.finfo(prior.dtype).tiny)
    mass = torch.where(visited, probs, torch.zeros_like(probs)).sum(-1, keepdim=True)
    weighted = torch.where(visited, probs * q / mass.clamp(min=1e-30), torch.zeros_like(q))
    mixed = (raw_value + total * weighted.sum(-1)) / (total + 1.0)
    completed = torch.where(visited, q, mixed[..., None])
    low = completed.amin(-1, keepdim=True)
    high = completed.amax(-1, keepdim=True)
    rescaled = (completed - low) / (high - low).clamp(min=1e-8)
    scale = (settings.maxvisit_init + visits.amax(-1, keepdim=True)) * settings.value_scale
    return scale * rescaled


def improved_policy(
    q: Tensor, visits: Tensor, prior: Tensor, raw_value: Tensor, settings: GumbelSettings
) -> Tensor:
    """``softmax(logits + sigma(completed Q))`` of edge rows ``[..., A]``: the interior rule's
    Q transform."""
    return torch.softmax(logits_of(prior) + completed_q(q, visits, prior, raw_value, settings), -1)


def interior_scores(q: Tensor, visits: Tensor, prior: Tensor, c: float, total: Tensor) -> Tensor:
    """Gumbel MuZero's deterministic interior score; `q` is the :func:`improved_policy`
    (`prior` and `c` unused)."""
    return q - visits / (1.0 + total)


def gumbel_noise(seeds: Tensor, actions: int, scale: float, dtype: torch.dtype) -> Tensor:
    """Gumbel(0, scale) draws ``[B, A]`` from a counter-based hash of (root seed, action): the
    same whatever the batch holds."""
    a = torch.arange(actions, device=seeds.device)
    x = (seeds[:, None] * 0x27D4EB2F + a * 0x165667B1 + 0x3C6EF372) & 0xFFFFFFFF
    for _ in range(3):
        x = ((x ^ (x >> 15)) * 0x2C1B3C6D) & 0xFFFFFFFF
    uniform = ((x ^ (x >> 16)).to(torch.float64) + 0.5) / 2.0**32
    return (-torch.log(-torch.log(uniform)) * scale).to(dtype)


class GumbelRoot:
    """The root rule of one search over ``[B]`` roots with root prior and legal actions
    ``[B, A]`` (only legal actions are considered; each root halves its own number)."""

    def __init__(
        self,
        settings: GumbelSettings,
        seeds: Tensor,
        prior: Tensor,
        legal: Tensor,
        simulations: int,
    ) -> None:
        b, actions = prior.shape
        self.settings = settings
        self.noise = gumbel_noise(seeds, actions, settings.scale, prior.dtype)
        uniform = legal / legal.sum(-1, keepdim=True).clamp(min=1)
        mix = settings.prior_mix
        self.logits = logits_of((1 - mix) * prior + mix * uniform.to(prior.dtype))
        m = min(settings.considered, actions)
        low = torch.full_like(self.logits, float("-inf"))
        top = torch.where(legal, self.noise + self.logits, low).topk(m, dim=-1).indices
        self.considered = torch.zeros_like(legal).scatter_(1, top, True) & legal
        count = self.considered.sum(-1)
        plans = {int(k): halving_plan(int(k), simulations) for k in count.unique().tolist()}
        self.plan = torch.tensor([plans[int(k)] for k in count.tolist()], device=prior.device)
        self.sizes = max(len(set(plan)) for plan in plans.values())
        """the most standing-set sizes a root's plan has (passes of :meth:`select`)"""

    def scores(self, q: Tensor, visits: Tensor, prior: Tensor, raw_value: Tensor) -> Tensor:
        """``g + logits + sigma(completed Q)`` of the root actions ``[B, A]``."""
        sigma = completed_q(q, visits, prior, raw_value, self.settings)
        return self.noise + self.logits + sigma

    def select(
        self, score: Tensor, visits: Tensor, capacity: Tensor, width: int
    ) -> tuple[Tensor, Tensor]:
        """Root actions ``[B, width]`` for the walkers of a wave, one after another (a virtual
        visit each): of the actions standing at this point of the plan (the best by `score` of
        the considered), the least visited, ties by score; never one whose `capacity` ``[B, A]``
        (the walkers its subtree can take in the wave) earlier walkers have filled (when none is
        left, the wave ends early there). Counting visits instead of following mctx's exact
        visit sequence keeps the halving on course when an action's subtree is full and its
        walkers go to the next one.

        The walkers' sequential rule computed at once: while the standing set stays the same,
        walker after walker takes the next of the (action, virtual visit) slots ordered by
        (visits + virtual visits, rank by score); the standing set only shrinks as visits add
        up, so one such pass per size it takes in the wave (a walker that finds no slot leaves
        none to those after it)."""
        b, actions = visits.shape
        device = visits.device
        place = self._places(score)
        walker = torch.arange(width, device=device)
        plan_step = (visits.sum(-1).long()[:, None] + walker).clamp(max=self.plan.shape[1] - 1)
        standing = self.plan.gather(1, plan_step)  # [B, W], walker k's if all before it went
        virtual = torch.arange(width, dtype=torch.float64, device=device)
        counts = visits.to(torch.float64)
        added = torch.zeros_like(counts)  # walkers of this wave per action so far
        chosen = torch.zeros(b, width, dtype=torch.long, device=device)
        found = torch.zeros(b, width, dtype=torch.bool, device=device)
        start = torch.zeros(b, 1, dtype=torch.long, device=device)
        for _ in range(self.sizes):
            size = standing.gather(1, start.clamp(max=width - 1))
            turn = walker - start  # each walker's turn in this pass
            length = ((standing == size) & (turn >= 0)).sum(-1, keepdim=True)
            allowed = self.considered & (place < size)
            open_ = allowed[..., None] & (added[..., None] + virtual < capacity[..., None])
            key = (counts[..., None] + virtual) * actions + place[..., None]
            key = torch.where(open_, key, torch.inf).flatten(1)  # [B, A * W]: slot a * W + j
            ordered = key.sort(-1).indices[:, :width]
            mine = (turn >= 0) & (turn < length)
            slot = ordered.gather(1, turn.clamp(0, width - 1))
            went = mine & (key.gather(1, slot) < torch.inf)
            action = torch.where(went, slot // width, 0)
            chosen = torch.where(mine, action, chosen)
            found = found | went
            now = torch.zeros_like(counts).scatter_add_(1, action, went.to(counts.dtype))
            counts, added = counts + now, added + now
            start = start + length
        return chosen, found

    def _places(self, score: Tensor) -> Tensor:
        """Each root action's rank by `score` among the considered ones ``[B, A]`` (0: the
        best; ties to the lower action; the others after them)."""
        low = torch.full_like(score, float("-inf"))
        ranked = torch.where(self.considered, score, low).argsort(
            dim=-1, descending=True, stable=True
        )
        return ranked.argsort(-1)

    def exhausted(self, score: Tensor, visits: Tensor, solved: Tensor) -> Tensor:
        """Roots ``[B]`` whose every action standing now is `solved` ``[B, A]``: more visits
        could not add a node there (the standing set only shrinks)."""
        standing = self.considered & (self._places(score) < self._standing(visits))
        return (~standing | solved).all(-1)

    def _standing(self, visits: Tensor) -> Tensor:
        """How many root actions ``[B, 1]`` stand after the root's visits so far."""
        step = visits.sum(-1).long().clamp(max=self.plan.shape[1] - 1)
        return self.plan.gather(1, step[:, None])

    def decide(self, score: Tensor, visits: Tensor) -> Tensor:
        """The best by `score` ``[B]`` of the considered actions that lasted into the last
        phases: visited at least half as often as the most visited (mctx: the most visited,
        which waves of walkers blur by a visit or two)."""
        most = torch.where(self.considered, visits, -1.0).amax(-1, keepdim=True)
        lasted = self.considered & (visits >= most / 2)
        return torch.where(lasted, score, torch.full_like(score, float("-inf"))).argmax(-1)
