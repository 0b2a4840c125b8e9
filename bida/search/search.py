"""The batched tree search (paper Algorithm 1) as a function of tensors, after mctx.

Each simulation runs on all ``B`` roots at once: a selection walk down the tree (a Python loop
over depth with an active mask), one batched model call that expands every root's selected
edge, one evaluation of the new leaves, and one vectorised backup along the walked path.
``bida`` scores edges with PUCT and the policy network's prior and values leaves with the value
network; ``mcts`` scores with UCB1 (uniform prior) and values leaves by random-action rollouts.

Rules beyond the paper, chosen here:

* an unvisited edge's Q, for PUCT, is its node's own evaluation V_psi(s) (first-play value);
  UCB1 tries every unvisited edge first. Ties go to the larger prior, then the lower index.
* a walk stops at an edge not expanded yet (expand it), or at an expanded child that is
  terminal or at ``max_depth`` (no new node: that leaf is evaluated and backed up again).
* terminal leaves have R = 0 (the evaluation is computed batched and discarded there).
* backup as Algorithm 1 (R <- r + gamma R from R = V(s_{t+1})): the edge at depth tau gets
  sum_{t' >= tau} gamma^(t' - tau) r_t' + gamma^(t + 1 - tau) V(s_{t+1}) (eq. 16 up to the
  exponent of the leaf's discount, which Algorithm 1 fixes).
* the decision is the root's most visited action, ties broken by Q (``decision=visits``): the
  count is what the search converged on and is robust to one lucky return; ``decision=q`` takes
  the highest Q among visited root actions (the paper's "highest-value child").
* rolling optimisation: a fresh tree per decision (no subtree reuse: the world moves its
  vehicles with IDM / MOBIL, not the model's constant velocity, so the old subtree is stale).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import NamedTuple

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.search.config import SearchConfig
from bida.search.models import TransitionModel
from bida.search.selection import SCORES, select
from bida.search.tree import NONE, Tree

Prior = Callable[[Tensor], Tensor]
"""observation ``[B, ...]`` -> action probabilities ``[B, A]`` (the policy network)."""
Value = Callable[[Tensor], Tensor]
"""observation ``[B, ...]`` -> state value ``[B]`` (the value network)."""


class SearchResult(NamedTuple):
    action: Tensor  # [B] the decision
    tree: Tree


def search(
    model: TransitionModel,
    root: TensorDict,
    config: SearchConfig,
    prior: Prior | None = None,
    value: Value | None = None,
    seed: int | Tensor = 0,
) -> SearchResult:
    """Search from the ``[B]`` root states `root` with `config.simulations` simulations.

    ``bida`` needs `prior` and `value`; ``mcts`` uses neither. `seed` (one per root ``[B]``, or
    an int for root 0 with the next ints for the others) drives the rollouts' random actions
    per root, so a batched search equals the single-root searches with the same seeds.
    """
    if config.method == "bida" and (prior is None or value is None):
        raise ValueError("method 'bida' needs a prior (policy) and a value function")
    with torch.inference_mode():
        tree = Tree.empty(root, config.simulations + 1, model.n_actions, _float(root))
        run = _Run(model, config, prior, value, tree, _seeds(seed, tree.batch_size[0], root))
        if config.method == "bida":
            observation = model.observe(root)
            tree.prior[:, 0] = prior(observation).to(tree.prior.dtype)
            tree.value[:, 0] = value(observation).to(tree.value.dtype)
        for simulation in range(config.simulations):
            run.simulate(simulation)
        action = decide(tree, config.decision)
    return SearchResult(action, tree)


def decide(tree: Tree, rule: str) -> Tensor:
    """The root's chosen action ``[B]`` under `rule` (``visits`` or ``q``)."""
    visits, q = tree.child_visits[:, 0], tree.q[:, 0]
    low = torch.full_like(q, float("-inf"))
    if rule == "visits":
        most = visits == visits.amax(-1, keepdim=True)
        return torch.where(most, q, low).argmax(-1)
    return torch.where(visits > 0, q, low).argmax(-1)


@dataclass
class _Run:
    """One search in progress: the model, networks and settings, and the tree's tensors held
    directly (updated in place) so that the loops skip the tensorclass's attribute lookups."""

    model: TransitionModel
    config: SearchConfig
    prior: Prior | None
    value: Value | None
    tree: Tree
    seeds: Tensor

    def __post_init__(self) -> None:
        self.t = {f.name: getattr(self.tree, f.name) for f in fields(self.tree)}
        self.rows = torch.arange(self.tree.batch_size[0], device=self.seeds.device)
        self.score = SCORES[self.config.method]
        self.c = self.config.c if self.config.method == "bida" else self.config.ucb_c
        depth = torch.arange(self.config.max_depth, device=self.seeds.device)
        lag = (depth[None, :] - depth[:, None]).to(self.t["q"].dtype)
        self.discounts = torch.where(lag >= 0, self.config.gamma**lag, torch.zeros_like(lag))

    def simulate(self, simulation: int) -> None:
        """One simulation on every root: select, expand, evaluate, back up."""
        t, rows, config = self.t, self.rows, self.config
        nodes, actions, length = self._select(simulation)
        node = nodes.gather(1, (length - 1)[:, None])[:, 0]
        action = actions.gather(1, (length - 1)[:, None])[:, 0]
        child = t["children"][rows, node, action]
        expand = child == NONE
        step = self.model.step(t["states"][rows, node], action)
        new = t["n_nodes"].clone()
        leaf = torch.where(expand, new, child)
        # the slot `new` is free in every root: write it unconditionally, link it where expanding
        t["states"][rows, new] = step.state
        t["parent"][rows, new] = node
        t["action"][rows, new] = action
        t["level"][rows, new] = length
        t["reward"][rows, new] = step.reward.to(t["reward"].dtype)
        t["terminal"][rows, new] = step.terminal
        if config.method == "bida":
            t["prior"][rows, new] = self.prior(step.observation).to(t["prior"].dtype)
            leaf_value = self.value(step.observation)
        else:
            leaf_value = self._rollout(step.state, step.terminal, simulation)
        leaf_value = leaf_value.to(t["value"].dtype)
        leaf_value = torch.where(step.terminal, torch.zeros_like(leaf_value), leaf_value)
        t["value"][rows, new] = leaf_value
        t["children"][rows, node, action] = leaf
        t["n_nodes"] += expand
        self._backup(nodes, actions, length, leaf, leaf_value)

    def _select(self, simulation: int) -> tuple[Tensor, Tensor, Tensor]:
        """Walk down from the roots: the path's nodes and actions ``[B, D]`` and its length
        ``[B]`` (entries past the length repeat the stop)."""
        t, rows, config = self.t, self.rows, self.config
        q, visits, prior, children = t["q"], t["child_visits"], t["prior"], t["children"]
        value, terminal = t["value"], t["terminal"]
        offset, scale = self._normalisation()
        node = torch.zeros_like(rows)
        active = torch.ones_like(rows, dtype=torch.bool)
        length = torch.ones_like(rows)
        path_nodes, path_actions = [], []
        # the deepest node after k simulations is at depth <= k: a bound known without a sync
        for depth in range(min(config.max_depth, simulation + 1)):
            n = visits[rows, node]
            edge_q = torch.where(n > 0, q[rows, node], value[rows, node][:, None])
            if scale is not None:
                edge_q = ((edge_q - offset) * scale).clamp(0.0, 1.0)
            p = prior[rows, node]
            action = select(self.score(edge_q, n, p, self.c), p)
            path_nodes.append(node)
            path_actions.append(action)
            child = children[rows, node, action]
            active = (
                active
                & (child != NONE)
                & ~terminal[rows, child.clamp(min=0)]
                & (depth + 1 < config.max_depth)
            )
            node = torch.where(active, child, node)
            length = length + active
            if _finished(active):
                break
        return torch.stack(path_nodes, 1), torch.stack(path_actions, 1), length

    def _normalisation(self) -> tuple[Tensor | None, Tensor | None]:
        """Offset and scale ``[B, 1]`` mapping each tree's Q range to [0, 1] (scale 0 until two
        different Q were seen), or None when Q is not normalised."""
        if not self.config.normalize_q:
            return None, None
        low, high = self.t["q_low"], self.t["q_high"]
        seen = high > low
        offset = torch.where(seen, low, torch.zeros_like(low))
        scale = torch.where(seen, 1.0 / (high - low).clamp(min=1e-12), torch.zeros_like(low))
        return offset[:, None], scale[:, None]

    def _backup(
        self, nodes: Tensor, actions: Tensor, length: Tensor, leaf: Tensor, leaf_value: Tensor
    ) -> None:
        """Eq. 15-16 on every edge of the path at once: returns R_tau, then the incremental
        mean of Q and one more visit. Entries past the path's end repeat its last edge, so
        they write the same numbers to the same place."""
        t, rows = self.t, self.rows
        depth = nodes.shape[1]
        last = (length - 1)[:, None]
        position = torch.arange(depth, device=rows.device).expand_as(nodes)
        on_path = position <= last
        below = torch.cat([nodes[:, 1:], leaf[:, None]], 1)  # the child each edge leads to
        below = torch.where(position == last, leaf[:, None], below)
        rewards = t["reward"].gather(1, below) * on_path
        returns = rewards @ self.discounts[:depth, :depth].T
        bootstrap = self.config.gamma ** (last + 1 - position).clamp(min=0).to(returns.dtype)
        returns = returns + bootstrap * leaf_value[:, None]
        index = position.clamp(max=last)
        edge = (nodes * t["q"].shape[-1] + actions).gather(1, index)
        returns = returns.gather(1, index)
        q = t["q"].view(rows.shape[0], -1)
        visits = t["child_visits"].view(rows.shape[0], -1)
        n = visits.gather(1, edge) + 1
        old = q.gather(1, edge)
        new = old + (returns - old) / n
        visits.scatter_(1, edge, n)
        q.scatter_(1, edge, new)
        torch.minimum(t["q_low"], new.amin(-1), out=t["q_low"])
        torch.maximum(t["q_high"], new.amax(-1), out=t["q_high"])

    def _rollout(self, state: TensorDict, terminal: Tensor, simulation: int) -> Tensor:
        """Discounted return of `config.rollout_horizon` uniformly random decisions from the
        new states (no bootstrap after the horizon; 0 from a terminal state on)."""
        ret = torch.zeros(terminal.shape, dtype=self.t["value"].dtype, device=terminal.device)
        alive = ~terminal
        discount = 1.0
        for k in range(self.config.rollout_horizon):
            action = _random_actions(self.seeds, simulation, k, self.model.n_actions)
            out = self.model.step(state, action)
            ret = ret + discount * out.reward.to(ret.dtype) * alive
            alive = alive & ~out.terminal
            state, discount = out.state, discount * self.config.gamma
        return ret


def _random_actions(seeds: Tensor, simulation: int, k: int, n_actions: int) -> Tensor:
    """Uniform actions ``[B]`` from a counter-based hash of (root seed, simulation, step): the
    same draws whatever the batch holds."""
    x = (seeds * 0x2545F491 + simulation * 0x9E3779B1 + k * 0x85EBCA6B) & 0xFFFFFFFF
    for _ in range(2):
        x = ((x ^ (x >> 16)) * 0x45D9F3B) & 0xFFFFFFFF
    return (x ^ (x >> 16)) % n_actions


def _seeds(seed: int | Tensor, batch: int, root: TensorDict) -> Tensor:
    if isinstance(seed, Tensor):
        return seed.to(device=root.device, dtype=torch.long).reshape(batch)
    return seed + torch.arange(batch, device=root.device)


def _finished(active: Tensor) -> bool:
    """On the CPU, whether no walk is active (cheap there, it saves iterations); on an
    accelerator never ask (it would synchronise the device)."""
    return active.device.type == "cpu" and not bool(active.any())


def _float(state: TensorDict) -> torch.dtype:
    floats = [t.dtype for t in state.values(True, True) if t.is_floating_point()]
    return floats[0] if floats else torch.float32
