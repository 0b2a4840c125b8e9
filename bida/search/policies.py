"""What makes a search BIDA's or plain MCTS, bound in one object (after mctx's ``policies.py``):
the edge score, the prior over a new node's edges, how a new leaf is valued, and its constant.
:func:`bida.search.search.search` is generic over a :class:`Policy`.

* ``bida``: PUCT (eq. 10-11) with the policy network's prior; leaves valued by the value network.
* ``mcts``: UCB1 with a uniform prior; leaves valued by random-action rollouts of the model.

``search.root=gumbel`` gives either Gumbel MuZero's root (:mod:`bida.search.gumbel`) with its
deterministic interior rule on completed Q, keeping the method's prior and leaf evaluation (for
``mcts`` the root is then valued by a rollout too).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from bida.search.config import RootRule, SearchConfig
from bida.search.gumbel import GumbelSettings, improved_policy, interior_scores
from bida.search.models import Step, TransitionModel
from bida.search.selection import Score, first_play_q, puct_scores, ucb1_scores

Prior = Callable[[Tensor], Tensor]
"""observation ``[B, W, ...]`` -> action probabilities ``[B, W, A]`` (the policy network)."""
Value = Callable[[Tensor], Tensor]
"""observation ``[B, W, ...]`` -> state value ``[B, W]`` (the value network)."""
QTransform = Callable[[Tensor, Tensor, Tensor, Tensor, Tensor | None, Tensor | None], Tensor]
"""(edge Q, visits, prior ``[B, N, A]``, node values ``[B, N]``, the tree's min-max offset and
scale ``[B, 1, 1]`` or None) -> what `score` ranks edges on, for every node of the trees at once
(mctx's Q transform)."""


def _observation(observation: Tensor) -> TensorDict:
    return TensorDict(observation=observation, batch_size=observation.shape[:-2])


def module_prior(actor: TensorDictModuleBase) -> Prior:
    """A TorchRL actor (``observation`` -> a categorical distribution, ``get_dist``) as the
    prior: its probabilities, nothing sampled."""
    return lambda observation: actor.get_dist(_observation(observation)).probs


def module_value(value: TensorDictModuleBase) -> Value:
    """A TorchRL value operator (``observation`` -> ``state_value`` ``[..., 1]``) as V(s)."""
    return lambda observation: value(_observation(observation))["state_value"].squeeze(-1)


def first_play_q_transform(q, visits, prior, value, offset, scale) -> Tensor:
    """PUCT's and UCB1's Q: :func:`~bida.search.selection.first_play_q` (`prior` unused)."""
    return first_play_q(q, visits, value, offset, scale)


@dataclass(frozen=True)
class Policy:
    """A search method: `score` ranks a node's edges (exploration constant `c`) on their
    `q_transform`; `prior` gives a node's edge prior from its observation (None: uniform);
    `evaluate` values new leaves from their :class:`~bida.search.models.Step` (model, root
    context, step, root seeds, simulation index)."""

    name: str
    score: Score
    c: float
    prior: Prior | None
    evaluate: Callable[[TransitionModel, TensorDict, Step, Tensor, Tensor], Tensor]
    first_play: bool
    """unvisited edges take their node's evaluation as Q (so the root is evaluated too)"""
    q_transform: QTransform = first_play_q_transform
    gumbel: GumbelSettings | None = None
    """Gumbel MuZero's root and completed Q (None: the paper's PUCT / plain UCB1 everywhere)"""


def network_value(value: Value) -> Callable:
    """Leaves valued by the value network V_psi(s) of their observation."""

    def evaluate(model, context, step: Step, seeds: Tensor, simulation: Tensor) -> Tensor:
        return value(step.observation)

    return evaluate


def rollout_value(horizon: int, gamma: float) -> Callable:
    """Leaves valued by the discounted return of `horizon` uniformly random decisions of the
    model (no bootstrap after the horizon; 0 from a terminal state on). The actions come from a
    counter-based hash of (root seed, simulation, step): the same whatever the batch holds."""

    def evaluate(model, context, step: Step, seeds: Tensor, simulation: Tensor) -> Tensor:
        state, alive = step.state, ~step.terminal
        ret = torch.zeros(alive.shape, dtype=torch.float64, device=alive.device)
        discount = 1.0
        for k in range(horizon):
            action = random_actions(seeds, simulation, k, model.n_actions)
            out = model.step(context, state, action)
            ret = ret + discount * out.reward.to(ret.dtype) * alive
            alive = alive & ~out.terminal
            state, discount = out.state, discount * gamma
        return ret

    return evaluate


def random_actions(seeds: Tensor, simulation: Tensor, k: int, n_actions: int) -> Tensor:
    """Uniform actions from a counter-based hash of (root seed, simulation, step)."""
    x = (seeds * 0x2545F491 + simulation * 0x9E3779B1 + k * 0x85EBCA6B) & 0xFFFFFFFF
    for _ in range(2):
        x = ((x ^ (x >> 16)) * 0x45D9F3B) & 0xFFFFFFFF
    return (x ^ (x >> 16)) % n_actions


def bida_policy(config: SearchConfig, prior: Prior, value: Value) -> Policy:
    """BIDA: PUCT with the policy network's prior, leaves valued by the value network."""
    return Policy("bida", puct_scores, config.c, prior, network_value(value), first_play=True)


def mcts_policy(config: SearchConfig) -> Policy:
    """Plain MCTS: UCB1, a uniform prior, random rollouts at the leaves."""
    evaluate = rollout_value(config.rollout_horizon, config.discount)
    return Policy("mcts", ucb1_scores, config.ucb_c, None, evaluate, first_play=False)


def with_gumbel_root(policy: Policy, config: SearchConfig) -> Policy:
    """`policy` with Gumbel MuZero's root (Gumbel-top-k, sequential halving) and its
    deterministic interior selection on completed Q; the prior and leaf evaluation stay."""
    settings = GumbelSettings(
        config.considered,
        config.gumbel_scale,
        config.maxvisit_init,
        config.value_scale,
        config.prior_mix,
    )

    def q_transform(q, visits, prior, value, offset, scale) -> Tensor:
        return improved_policy(q, visits, prior, value, settings)

    return replace(
        policy, score=interior_scores, first_play=True, q_transform=q_transform, gumbel=settings
    )


def make_policy(
    method: str, config: SearchConfig, prior: Prior | None = None, value: Value | None = None
) -> Policy:
    """The policy of `method` (``bida`` needs `prior` and `value`; ``mcts`` uses neither)."""
    if method == "mcts":
        policy = mcts_policy(config)
    elif method != "bida":
        raise ValueError(f"no search method {method!r} (choose from bida, mcts)")
    elif prior is None or value is None:
        raise ValueError("method 'bida' needs a prior (policy) and a value function")
    else:
        policy = bida_policy(config, prior, value)
    return with_gumbel_root(policy, config) if config.root == RootRule.gumbel else policy
