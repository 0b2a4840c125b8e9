"""The batched tree search (paper Algorithm 1) as a function of tensors, after mctx.

Simulations run in waves: a wave sends ``parallel`` walkers down each of the ``B`` trees at
once (a Python loop over depth with an active mask), walkers meeting at a node spread over its
edges by virtual visits (:mod:`bida.search.selection`), then one batched model call expands every
walker's selected edge, one evaluation values the new leaves, and one vectorised backup adds
all the walked paths. ``simulations`` is the total budget (the last wave takes the remainder);
``parallel = 1`` is the sequential algorithm. ``bida`` scores edges with PUCT and the policy
network's prior and values leaves with the value network; ``mcts`` scores with UCB1 (uniform
prior) and values leaves by random-action rollouts.

Rules beyond the paper, chosen here:

* an unvisited edge's Q, for PUCT, is its node's own evaluation V_psi(s) (first-play value);
  UCB1 tries every unvisited edge first. Ties go to the larger prior, then the lower index.
* a walk stops at an edge not expanded yet (expand it), or at an expanded child that is
  terminal or at ``max_depth`` (no new node: that leaf is evaluated and backed up again).
  Walkers of one wave that stop at the same unexpanded edge share the one node it creates.
* terminal leaves have R = 0 (the evaluation is computed batched and discarded there).
* backup as Algorithm 1 (R <- r + gamma R from R = V(s_{t+1})): the edge at depth tau gets
  sum_{t' >= tau} gamma^(t' - tau) r_t' + gamma^(t + 1 - tau) V(s_{t+1}) (eq. 16 up to the
  exponent of the leaf's discount, which Algorithm 1 fixes); an edge several walkers of a wave
  crossed takes the mean of all their returns at once.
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

from bida.search.config import Decision, SearchConfig
from bida.search.models import Root, TransitionModel
from bida.search.selection import SCORES, select
from bida.search.tree import NONE, Tree

Prior = Callable[[Tensor], Tensor]
"""observation ``[B, W, ...]`` -> action probabilities ``[B, W, A]`` (the policy network)."""
Value = Callable[[Tensor], Tensor]
"""observation ``[B, W, ...]`` -> state value ``[B, W]`` (the value network)."""


class SearchResult(NamedTuple):
    action: Tensor  # [B] the decision
    tree: Tree


def search(
    model: TransitionModel,
    root: Root,
    config: SearchConfig,
    prior: Prior | None = None,
    value: Value | None = None,
    seed: int | Tensor = 0,
    method: str = "bida",
) -> SearchResult:
    """Search from the ``[B]`` roots `root` with `config.simulations` simulations.

    `method` is ``bida`` (PUCT with `prior`, leaves valued by `value`) or ``mcts`` (UCB1, random
    rollouts; it uses neither network). `seed` (one per root ``[B]``, or an int for root 0 with
    the next ints for the others) drives the rollouts' random actions per root, so a batched
    search equals the single-root searches with the same seeds.
    """
    if method not in SCORES:
        raise ValueError(f"no search method {method!r} (choose from {', '.join(SCORES)})")
    if method == "bida" and (prior is None or value is None):
        raise ValueError("method 'bida' needs a prior (policy) and a value function")
    with torch.inference_mode():
        state = root.state
        tree = Tree.empty(state, config.simulations + 1, model.n_actions, _float(state))
        seeds = _seeds(seed, tree.batch_size[0], state)
        run = _Run(model, config, method, prior, value, tree, root.context, seeds)
        if method == "bida":
            observation = model.observe(root.context, state[:, None])
            tree.prior[:, 0] = prior(observation)[:, 0].to(tree.prior.dtype)
            tree.value[:, 0] = value(observation)[:, 0].to(tree.value.dtype)
        done = 0
        while done < config.simulations:
            width = min(config.parallel, config.simulations - done)
            run.wave(done, width)
            done += width
        action = decide(tree, config.decision)
    return SearchResult(action, tree)


def decide(tree: Tree, rule: Decision) -> Tensor:
    """The root's chosen action ``[B]`` under `rule` (``visits`` or ``q``)."""
    visits, q = tree.child_visits[:, 0], tree.child_q[:, 0]
    low = torch.full_like(q, float("-inf"))
    if rule == Decision.visits:
        most = visits == visits.amax(-1, keepdim=True)
        return torch.where(most, q, low).argmax(-1)
    return torch.where(visits > 0, q, low).argmax(-1)


@dataclass
class _Run:
    """One search in progress: the model, settings, method and networks, and the tree's
    tensors held directly (updated in place; the node states as their leaves) so that the loops
    skip the tensorclass's and TensorDict's lookups."""

    model: TransitionModel
    config: SearchConfig
    method: str
    prior: Prior | None
    value: Value | None
    tree: Tree
    context: TensorDict
    seeds: Tensor

    def __post_init__(self) -> None:
        device = self.seeds.device
        self.t = {f.name: getattr(self.tree, f.name) for f in fields(self.tree)}
        states = self.tree.states
        self.states = {key: states.get(key) for key in states.keys(True, True)}
        self.rows = torch.arange(self.tree.batch_size[0], device=device)[:, None]
        self.c = self.config.c if self.method == "bida" else self.config.ucb_c
        depth = torch.arange(self.config.max_depth, device=device)
        lag = (depth[None, :] - depth[:, None]).to(self.t["child_q"].dtype)
        self.discounts = torch.where(lag >= 0, self.config.gamma**lag, torch.zeros_like(lag))
        self.walkers = torch.arange(self.config.parallel, device=device)
        self.earlier = self.walkers[None, :] < self.walkers[:, None]  # [w, w']: w' before w

    def wave(self, done: int, width: int) -> None:
        """`width` simulations on every root, `done` of them run before: select, expand,
        evaluate, back up."""
        t, rows = self.t, self.rows
        nodes, actions, length = self._select(done, width)
        last = (length - 1)[..., None]
        node, action = nodes.gather(-1, last)[..., 0], actions.gather(-1, last)[..., 0]
        child = t["children"][rows, node, action]
        unexpanded = child == NONE
        edge = node * t["child_q"].shape[-1] + action
        same = (edge[:, :, None] == edge[:, None, :]) & unexpanded[:, None, :]
        expand = unexpanded & ~(same & self.earlier[:width, :width]).any(-1)
        expanded = expand.sum(-1, keepdim=True)
        # new nodes first, then scratch slots for the other walkers' results (all free)
        position = torch.where(expand, expand.cumsum(-1), expanded + (~expand).cumsum(-1)) - 1
        slot = t["n_nodes"][:, None] + position
        creator = (same & expand[:, None, :]).long().argmax(-1)
        leaf = torch.where(unexpanded, slot.gather(1, creator), child)
        state = {key: value[rows, node] for key, value in self.states.items()}
        step = self.model.step(self.context, TensorDict(state, node.shape), action)
        for key, value in step.state.items(True, True):
            self.states[key][rows, slot] = value
        t["parent"][rows, slot] = node
        t["action"][rows, slot] = action
        t["level"][rows, slot] = length
        t["reward"][rows, slot] = step.reward.to(t["reward"].dtype)
        t["terminal"][rows, slot] = step.terminal
        if self.method == "bida":
            t["prior"][rows, slot] = self.prior(step.observation).to(t["prior"].dtype)
            leaf_value = self.value(step.observation)
        else:
            simulation = torch.arange(done, done + width, device=rows.device)
            leaf_value = self._rollout(step.state, step.terminal, simulation)
        leaf_value = leaf_value.to(t["value"].dtype)
        leaf_value = torch.where(step.terminal, torch.zeros_like(leaf_value), leaf_value)
        t["value"][rows, slot] = leaf_value
        t["children"][rows, node, action] = leaf
        t["n_nodes"] += expanded[:, 0]
        self._backup(nodes, actions, length, leaf, leaf_value)

    def _select(self, done: int, width: int) -> tuple[Tensor, Tensor, Tensor]:
        """Walk `width` walkers down each tree: the paths' nodes and actions ``[B, W, D]`` and
        their lengths ``[B, W]`` (entries past a length repeat its stop)."""
        t, rows, config = self.t, self.rows, self.config
        q, visits, prior, children = t["child_q"], t["child_visits"], t["prior"], t["children"]
        value, terminal = t["value"], t["terminal"]
        offset, scale = self._normalisation()
        earlier = self.earlier[:width, :width]
        first = torch.full_like(rows, width)  # walkers at each root at depth 0
        node = torch.zeros(rows.shape[0], width, dtype=torch.long, device=rows.device)
        action = torch.zeros_like(node)
        active = torch.ones_like(node, dtype=torch.bool)
        length = torch.ones_like(node)
        path_nodes, path_actions = [], []
        # the deepest node after k simulations is at depth <= k: a bound known without a sync
        for depth in range(min(config.max_depth, done + 1)):
            at = node[:, :1] if depth == 0 else node  # depth 0: all at the root, one row each
            n, edge_q, p = visits[rows, at], q[rows, at], prior[rows, at]
            edge_q = torch.where(n > 0, edge_q, value[rows, at][..., None])
            if depth == 0:
                rank, count, slots = self.walkers[:width].expand(*first.shape, width), first, width
            else:
                together = (node[:, :, None] == node[:, None, :]) & active[:, None, :]
                rank, count = (together & earlier).sum(-1)[..., None], together.sum(-1)
                slots = _most(count, width)
            if scale is not None:
                edge_q = ((edge_q - offset) * scale).clamp(0.0, 1.0)
            chosen = select(self.method, edge_q, n, p, self.c, rank, count, slots)
            action = torch.where(active, chosen.view_as(action), action)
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
        return torch.stack(path_nodes, -1), torch.stack(path_actions, -1), length

    def _normalisation(self) -> tuple[Tensor | None, Tensor | None]:
        """Offset and scale ``[B, 1, 1]`` mapping each tree's Q range to [0, 1] (scale 0 until
        two different Q were seen), or None when Q is not normalised."""
        if not self.config.normalize_q:
            return None, None
        low, high = self.t["q_low"], self.t["q_high"]
        seen = high > low
        offset = torch.where(seen, low, torch.zeros_like(low))
        scale = torch.where(seen, 1.0 / (high - low).clamp(min=1e-12), torch.zeros_like(low))
        return offset[:, None, None], scale[:, None, None]

    def _backup(
        self, nodes: Tensor, actions: Tensor, length: Tensor, leaf: Tensor, leaf_value: Tensor
    ) -> None:
        """Eq. 15-16 on every edge of every path at once: returns R_tau, then each edge's mean
        of Q over its old visits and the new returns, and one more visit per return. Entries
        past a path's end repeat its last edge and carry weight 0."""
        t = self.t
        b, _, depth = nodes.shape
        last = (length - 1)[..., None]
        position = torch.arange(depth, device=nodes.device).expand_as(nodes)
        on_path = position <= last
        below = torch.cat([nodes[..., 1:], leaf[..., None]], -1)  # the child each edge leads to
        below = torch.where(position == last, leaf[..., None], below)
        rewards = t["reward"].gather(1, below.flatten(1)).view_as(below) * on_path
        returns = rewards @ self.discounts[:depth, :depth].T
        bootstrap = self.config.gamma ** (last + 1 - position).clamp(min=0).to(returns.dtype)
        weight = on_path.to(returns.dtype).flatten(1)
        returns = (returns + bootstrap * leaf_value[..., None]).flatten(1) * weight
        edge = (nodes * t["child_q"].shape[-1] + actions).flatten(1)
        q, visits = t["child_q"].view(b, -1), t["child_visits"].view(b, -1)
        count = torch.zeros_like(visits).scatter_add_(1, edge, weight)
        total = torch.zeros_like(q).scatter_add_(1, edge, returns)
        after = visits + count
        q.copy_(torch.where(count > 0, (q * visits + total) / after.clamp(min=1.0), q))
        visits.copy_(after)
        touched = q.gather(1, edge)
        torch.minimum(t["q_low"], touched.amin(-1), out=t["q_low"])
        torch.maximum(t["q_high"], touched.amax(-1), out=t["q_high"])

    def _rollout(self, state: TensorDict, terminal: Tensor, simulation: Tensor) -> Tensor:
        """Discounted return of `config.rollout_horizon` uniformly random decisions from the
        new states ``[B, W]`` (no bootstrap after the horizon; 0 from a terminal state on)."""
        ret = torch.zeros(terminal.shape, dtype=self.t["value"].dtype, device=terminal.device)
        alive = ~terminal
        discount = 1.0
        for k in range(self.config.rollout_horizon):
            action = _random_actions(self.seeds[:, None], simulation, k, self.model.n_actions)
            out = self.model.step(self.context, state, action)
            ret = ret + discount * out.reward.to(ret.dtype) * alive
            alive = alive & ~out.terminal
            state, discount = out.state, discount * self.config.gamma
        return ret


def _random_actions(seeds: Tensor, simulation: Tensor, k: int, n_actions: int) -> Tensor:
    """Uniform actions from a counter-based hash of (root seed, simulation, step), broadcast
    over seeds and simulations: the same draws whatever the batch holds."""
    x = (seeds * 0x2545F491 + simulation * 0x9E3779B1 + k * 0x85EBCA6B) & 0xFFFFFFFF
    for _ in range(2):
        x = ((x ^ (x >> 16)) * 0x45D9F3B) & 0xFFFFFFFF
    return (x ^ (x >> 16)) % n_actions


def _seeds(seed: int | Tensor, batch: int, root: TensorDict) -> Tensor:
    if isinstance(seed, Tensor):
        return seed.to(device=root.device, dtype=torch.long).reshape(batch)
    return seed + torch.arange(batch, device=root.device)


def _most(count: Tensor, width: int) -> int:
    """On the CPU, the most walkers at one node (fewer virtual-visit slots to score); on an
    accelerator the wave's width (no sync)."""
    return int(count.max()) if count.device.type == "cpu" else width


def _finished(active: Tensor) -> bool:
    """On the CPU, whether no walk is active (cheap there, it saves iterations); on an
    accelerator never ask (it would synchronise the device)."""
    return active.device.type == "cpu" and not bool(active.any())


def _float(state: TensorDict) -> torch.dtype:
    floats = [t.dtype for t in state.values(True, True) if t.is_floating_point()]
    return floats[0] if floats else torch.float32
