"""The batched tree search (paper Algorithm 1) as a function of tensors, after mctx.

Simulations run in waves: a wave sends ``parallel`` walkers down each of the ``B`` trees at
once (a Python loop over depth with an active mask), walkers meeting at a node spread over its
edges by virtual visits (:mod:`bida.search.selection`), then one batched model call expands the
edges the walkers stopped at, the policy values the new leaves, and one vectorised backup adds
the walked paths. What is BIDA's and what is plain MCTS's (edge score, prior, leaf evaluation) is
the :class:`~bida.search.policies.Policy`; this module is generic.

Budget: ``simulations`` is the number of new nodes a search adds, and each costs exactly one
model call (one state stepped): two walkers never expand the same edge, walkers are sent into a
subtree only as many as it has open unexpanded edges (the rest spill over to the next best
edges; a walker drops out of its wave only when its root's whole tree is taken), and walkers of
a root past its budget do nothing.
A search ends early when its root is solved. ``parallel = 1`` is the sequential algorithm.

Rules beyond the paper, chosen here:

* an unvisited edge's Q, for PUCT, is its node's own evaluation V_psi(s) (first-play value);
  UCB1 tries every unvisited edge first. Ties go to the larger prior, then the lower index.
* legal actions only (the model's ``legal``: a meta-action that would repeat IDLE, such as a
  lane change off the road, gets no edge): masked in selection, the prior and the Gumbel root.
* solved nodes (MCTS-solver, deterministic model): a terminal node (value 0), a node at
  ``max_depth`` (its evaluation), and a node whose every legal edge leads to a solved child (value
  ``max_a r + gamma V(child)``) have a known value. The edge into a solved child holds that
  exact Q; no walker enters a solved node again, so a known value is never charged twice.
  Every other edge's Q is the mean of its returns raised to the best return of a path the tree
  holds from it to a terminal node: the model is deterministic, so that path can be taken, and
  the mean alone sinks below it once walkers, kept out of a solved win, explore its siblings
  (proven values as lower bounds, in the manner of score-bounded MCTS; a depth-limit node's
  value is an estimate and bounds nothing).
* backup as Algorithm 1 (R <- r + gamma R from R = V(s_{t+1})): the edge at depth tau gets
  sum_{t' >= tau} gamma^(t' - tau) r_t' + gamma^(t + 1 - tau) V(s_{t+1}) (eq. 16 up to the
  exponent of the leaf's discount, which Algorithm 1 fixes); an edge several walkers of a wave
  crossed takes the mean of all their returns at once.
* the decision (``decision=visits``) is the root's most visited unsolved action, ties broken by
  Q: the count is what the search converged on and is robust to one lucky return; a solved root
  action whose exact Q is higher wins over it (and when every root action is solved, the best
  exact Q, under the Gumbel root too). ``decision=q`` takes the highest Q among visited root
  actions (the paper's "highest-value child").
* rolling optimisation: a fresh tree per decision (no subtree reuse: the world moves its
  vehicles with IDM / MOBIL, not the model's constant velocity, so the old subtree is stale).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import torch
from tensordict import TensorDict
from torch import Tensor

from bida.search.compiled import compile_function, inference_root
from bida.search.config import Decision, SearchConfig
from bida.search.gumbel import GumbelRoot
from bida.search.models import Root, Step, TransitionModel
from bida.search.policies import Policy
from bida.search.selection import at_children, edge_capacity, select
from bida.search.tree import NONE, Tree


class SearchResult(NamedTuple):
    action: Tensor  # [B] the decision
    tree: Tree


def search(
    model: TransitionModel,
    root: Root,
    config: SearchConfig,
    policy: Policy,
    seed: int | Tensor = 0,
) -> SearchResult:
    """Search from the ``[B]`` roots `root`, adding at most `config.simulations` nodes to each
    tree, with the edge score, prior and leaf evaluation of `policy`. `seed` (one per root
    ``[B]``, or an int for root 0 with the next ints for the others) drives any random choice
    of the policy per root, so a batched search equals the single-root searches with the same
    seeds."""
    with torch.inference_mode():
        if config.compile:
            root = inference_root(root)
        state = root.state
        tree = Tree.empty(state, config.simulations + 1, model.n_actions, _float(state))
        seeds = _seeds(seed, tree.batch_size[0], state)
        run = _Run(model, config, policy, tree, root.context, seeds)
        run.set_prior(
            torch.zeros_like(tree.n_nodes), model.legal(root.context, state[:, None])[:, 0], state
        )
        if policy.first_play:
            run.value_root(state)
        run.start()
        for wave in range(2 * config.simulations):
            if not run.wave(wave):
                break
        action = run.decide()
    return SearchResult(action, tree)


def decide(tree: Tree, rule: Decision) -> Tensor:
    """The root's chosen action ``[B]`` under `rule` (``visits`` or ``q``, see the module)."""
    visits, q = tree.child_visits[:, 0], tree.child_q[:, 0]
    low = torch.full_like(q, float("-inf"))
    if rule == Decision.q:
        return torch.where(visits > 0, q, low).argmax(-1)
    solved = root_edges_solved(tree)
    open_ = (visits > 0) & ~solved
    most = open_ & (visits == torch.where(open_, visits, -1.0).amax(-1, keepdim=True))
    best_open = torch.where(most, q, low).amax(-1, keepdim=True)
    exact = torch.where(solved, q, low)
    take_solved = exact.amax(-1, keepdim=True) > best_open
    return torch.where(take_solved, exact, torch.where(most, q, low)).argmax(-1)


def root_edges_solved(tree: Tree) -> Tensor:
    """Root edges ``[B, A]`` that lead to a solved child."""
    child = tree.children[:, 0]
    rows = torch.arange(child.shape[0], device=child.device)[:, None]
    return (child != NONE) & tree.solved[rows, child.clamp(min=0)]


@dataclass
class _Run:
    """One search in progress: the model, settings and policy, and the tree's tensors held
    directly (updated in place; the node states as their leaves) so that the loops skip the
    tensorclass's and TensorDict's lookups."""

    model: TransitionModel
    config: SearchConfig
    policy: Policy
    tree: Tree
    context: TensorDict
    seeds: Tensor

    def __post_init__(self) -> None:
        device = self.seeds.device
        self.t = {f.name: getattr(self.tree, f.name) for f in fields(self.tree)}
        states = self.tree.states
        self.states = {key: states.get(key) for key in states.keys(True, True)}
        self.rows = torch.arange(self.tree.batch_size[0], device=device)[:, None]
        depth = torch.arange(self.config.max_depth, device=device)
        lag = (depth[None, :] - depth[:, None]).to(self.t["child_q"].dtype)
        self.discounts = torch.where(lag >= 0, self.config.discount**lag, torch.zeros_like(lag))
        self.walkers = torch.arange(self.config.parallel, device=device)
        self.earlier = self.walkers[None, :] < self.walkers[:, None]  # [w, w']: w' before w
        self.select = compile_function(select) if self.config.compile else select

    def set_prior(self, slot: Tensor, legal: Tensor, state: TensorDict) -> None:
        """The roots' legal actions and prior (node `slot` ``[B]`` of every tree)."""
        observation = None
        if self.policy.prior is not None:
            observation = self.model.observe(self.context, state[:, None])
        self._set_prior(self.rows[:, 0], slot, legal, observation)

    def _set_prior(self, b: Tensor, slot: Tensor, legal: Tensor, observation: Tensor | None):
        """Nodes ``(b, slot)``: their legal actions ``[K, A]`` and prior over them (the policy
        network's on `observation` ``[K, 1, ...]``, renormalised; uniform without a network)."""
        t = self.t
        t["legal"][b, slot] = legal
        mass = legal.to(t["prior"].dtype)
        if self.policy.prior is not None:
            mass = mass * self.policy.prior(observation)[:, 0].to(mass.dtype)
        t["prior"][b, slot] = mass / mass.sum(-1, keepdim=True).clamp(min=1e-30)

    def start(self) -> None:
        """The root rule, once the roots' prior and evaluation are in the tree."""
        t, settings = self.t, self.policy.gumbel
        self.gumbel = None
        if settings is not None:
            prior = t["prior"][:, 0]
            legal = t["legal"][:, 0]
            self.gumbel = GumbelRoot(settings, self.seeds, prior, legal, self.config.simulations)

    def decide(self) -> Tensor:
        """The decision ``[B]``: the Gumbel root's, or :func:`decide` under the config's rule;
        at a solved root the best exact Q under either (the Gumbel root's visits there are
        not a halving's outcome: its schedule visits solved actions at no cost)."""
        if self.gumbel is None:
            return decide(self.tree, self.config.decision)
        action = self.gumbel.decide(self._root_scores(), self.t["child_visits"][:, 0])
        solved = self.t["solved"][:, 0]
        if not _any(solved):
            return action
        return torch.where(solved, decide(self.tree, Decision.visits), action)

    def _root_scores(self) -> Tensor:
        t = self.t
        return self.gumbel.scores(
            t["child_q"][:, 0], t["child_visits"][:, 0], t["prior"][:, 0], t["value"][:, 0]
        )

    def value_root(self, state: TensorDict) -> None:
        """The roots' own evaluation: the first-play value of their unvisited edges."""
        observation = self.model.observe(self.context, state[:, None])
        standing = torch.zeros_like(self.rows, dtype=torch.bool)
        step = Step(
            state[:, None], torch.zeros_like(standing, dtype=torch.float), standing, observation
        )
        value = self.policy.evaluate(
            self.model, self.context, step, self.seeds[:, None], 0 * self.rows
        )
        self.t["value"][:, 0] = value[:, 0].to(self.t["value"].dtype)

    def wave(self, wave: int) -> bool:
        """One wave of ``parallel`` walkers on every root: select, expand the edges they stopped
        at (one model call per new node), evaluate, back up, mark what is solved. False when no
        root added a node or a visit (every budget spent or every root solved)."""
        t, config = self.t, self.config
        if _all(t["n_nodes"] > config.simulations):  # every budget spent: nothing to select
            return False
        width = config.parallel
        nodes, actions, length, stopped, revisit = self._select(wave, width)
        if _any(revisit):  # the Gumbel root's schedule visits a solved root action: no node
            b, w = revisit.nonzero(as_tuple=True)
            index = (b, torch.zeros_like(b), actions[b, w, 0])
            t["child_visits"].index_put_(
                index, torch.ones_like(b, dtype=t["child_visits"].dtype), accumulate=True
            )
        last = (length - 1)[..., None]
        node, action = nodes.gather(-1, last)[..., 0], actions.gather(-1, last)[..., 0]
        left = config.simulations + 1 - t["n_nodes"][:, None]
        expand = stopped & ((stopped.cumsum(-1) - 1) < left)
        b, w = expand.nonzero(as_tuple=True)
        if b.numel() == 0:
            return _any(revisit)
        position = expand.cumsum(-1) - 1
        slot = (t["n_nodes"][:, None] + position)[b, w]
        parent, edge_action = node[b, w], action[b, w]
        state = TensorDict(
            {key: value[b, parent] for key, value in self.states.items()}, [b.numel()]
        )
        context = self.context[b]
        step = self.model.step(context, state[:, None], edge_action[:, None])
        for key, value in step.state.items(True, True):
            self.states[key][b, slot] = value[:, 0]
        t["parent"][b, slot] = parent
        t["action"][b, slot] = edge_action
        t["level"][b, slot] = length[b, w]
        t["reward"][b, slot] = step.reward[:, 0].to(t["reward"].dtype)
        terminal = step.terminal[:, 0]
        t["terminal"][b, slot] = terminal
        self._set_prior(b, slot, self.model.legal(context, step.state)[:, 0], step.observation)
        simulation = (wave * width + w)[:, None]
        leaf_value = self.policy.evaluate(
            self.model, context, step, self.seeds[b][:, None], simulation
        )
        leaf_value = leaf_value[:, 0].to(t["value"].dtype)
        leaf_value = torch.where(terminal, torch.zeros_like(leaf_value), leaf_value)
        t["value"][b, slot] = leaf_value
        t["solved"][b, slot] = terminal | (length[b, w] >= config.max_depth)
        t["children"][b, parent, edge_action] = slot
        t["n_nodes"] += expand.sum(-1)
        leaf = torch.zeros_like(node)
        leaf[b, w] = slot
        values = torch.zeros(node.shape, dtype=t["value"].dtype, device=node.device)
        values[b, w] = leaf_value
        self._backup(nodes, actions, length, leaf, values, expand)
        self._solve()
        return True

    def _select(self, wave: int, width: int) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Walk `width` walkers down each tree: the paths' nodes and actions ``[B, W, D]``,
        their lengths ``[B, W]`` (entries past a length repeat its stop), whether each stopped
        at an edge to expand (else its root had no room left and it drops out), and whether the
        root rule sent it to a solved root action (a visit, no node)."""
        t, rows, config, policy = self.t, self.rows, self.config, self.policy
        # what selection needs of every node in use, once per wave: the transformed Q, and the
        # edges open to walkers (legal, not into a solved subtree)
        q, visits, prior, children, value, solved, legal = self._in_use(
            "child_q", "child_visits", "prior", "children", "value", "solved", "legal"
        )
        edge_q = policy.q_transform(q, visits, prior, value, *self._normalisation())
        unexpanded = children == NONE
        open_edges = legal & (unexpanded | ~at_children(solved, children.clamp(min=0)))
        depth_bound = min(config.max_depth, wave + 1)  # after k waves no node is deeper than k
        capacity = edge_capacity(open_edges, unexpanded, children, depth_bound, width)
        root_scores = None if self.gumbel is None else self._root_scores()
        revisit = torch.zeros(rows.shape[0], width, dtype=torch.bool, device=rows.device)
        # roots that are done sit the wave out: solved, budget spent, or (Gumbel) every
        # standing action solved
        done = solved[:, 0] | (t["n_nodes"] > config.simulations)
        if root_scores is not None:
            solved_root = root_edges_solved(self.tree)
            done = done | self.gumbel.exhausted(root_scores, visits[:, 0], solved_root)
            # the schedule may visit a solved root action (a visit, no node): any walker of it
            root_room = torch.where(solved_root, width, capacity[:, 0])
        earlier = self.earlier[:width, :width]
        first = torch.full_like(rows, width)  # walkers at each root at depth 0
        node = torch.zeros(rows.shape[0], width, dtype=torch.long, device=rows.device)
        action = torch.zeros_like(node)
        active = ~done[:, None].expand_as(node)
        stopped = torch.zeros_like(active)
        length = torch.ones_like(node)
        path_nodes, path_actions = [], []
        # the deepest node after k waves is at depth <= k: a bound known without a sync
        for depth in range(depth_bound):
            at = node[:, :1] if depth == 0 else node  # depth 0: all at the root, one row each
            n, p, room = visits[rows, at], prior[rows, at], capacity[rows, at]
            if depth == 0:
                rank, count, slots = self.walkers[:width].expand(*first.shape, width), first, width
            else:
                together = (node[:, :, None] == node[:, None, :]) & active[:, None, :]
                rank, count = (together & earlier).sum(-1)[..., None], together.sum(-1)
                slots = _most(count, width)
            if depth == 0 and root_scores is not None:
                chosen, found = self.gumbel.select(root_scores, n[:, 0], root_room, width)
            else:
                chosen, found = self.select(
                    policy.score,
                    edge_q[rows, at],
                    n,
                    p,
                    policy.c,
                    rank,
                    count,
                    slots,
                    room,
                )
            chosen, found = chosen.view_as(action), found.view_as(active)
            action = torch.where(active, chosen, action)
            path_nodes.append(node)
            path_actions.append(action)
            nxt = children[rows, node, action]
            into_solved = (nxt != NONE) & solved[rows, nxt.clamp(min=0)]
            revisit = revisit | (active & found & into_solved)
            stopped = stopped | (active & found & (nxt == NONE))
            active = active & found & (nxt != NONE) & ~into_solved
            node = torch.where(active, nxt, node)
            length = length + active
            if _finished(active):
                break
        paths = torch.stack(path_nodes, -1), torch.stack(path_actions, -1)
        return *paths, length, stopped, revisit

    def _in_use(self, *keys: str) -> tuple[Tensor, ...]:
        """Views of the tree's tensors `keys` on the nodes in use (those below the largest
        tree's size; on an accelerator all, no sync): the per-wave passes over every node then
        cost what the trees hold, not what was preallocated."""
        size = self.t["n_nodes"]
        used = int(size.max()) if size.device.type == "cpu" else self.t["value"].shape[1]
        return tuple(self.t[key][:, :used] for key in keys)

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
        self,
        nodes: Tensor,
        actions: Tensor,
        length: Tensor,
        leaf: Tensor,
        leaf_value: Tensor,
        expand: Tensor,
    ) -> None:
        """Eq. 15-16 on every edge of every path at once: returns R_tau, then each edge's mean
        of Q over its old visits and the new returns, and one more visit per return. Entries
        past a path's end, and the paths of walkers that expanded nothing, carry weight 0."""
        t = self.t
        b, _, depth = nodes.shape
        last = (length - 1)[..., None]
        position = torch.arange(depth, device=nodes.device).expand_as(nodes)
        on_path = (position <= last) & expand[..., None]
        below = torch.cat([nodes[..., 1:], leaf[..., None]], -1)  # the child each edge leads to
        below = torch.where(position == last, leaf[..., None], below)
        rewards = t["reward"].gather(1, below.flatten(1)).view_as(below) * on_path
        returns = rewards @ self.discounts[:depth, :depth].T
        bootstrap = self.config.discount ** (last + 1 - position).clamp(min=0).to(returns.dtype)
        weight = on_path.to(returns.dtype).flatten(1)
        returns = (returns + bootstrap * leaf_value[..., None]).flatten(1) * weight
        edge = (nodes * t["child_q"].shape[-1] + actions).flatten(1)
        mean, visits = t["child_mean"].view(b, -1), t["child_visits"].view(b, -1)
        count = torch.zeros_like(visits).scatter_add_(1, edge, weight)
        total = torch.zeros_like(mean).scatter_add_(1, edge, returns)
        after = visits + count
        mean.copy_(torch.where(count > 0, (mean * visits + total) / after.clamp(min=1.0), mean))
        visits.copy_(after)
        touched = mean.gather(1, edge)
        torch.minimum(t["q_low"], touched.amin(-1), out=t["q_low"])
        torch.maximum(t["q_high"], touched.amax(-1), out=t["q_high"])

    def _solve(self) -> None:
        """Mark what the new nodes settle (see the module): edges into solved children take
        their exact Q, and a node whose every edge leads to a solved child is solved with the
        best of them, up the tree; a tree is at most ``max_depth`` deep, so as many passes.
        Then every visited edge's Q is its mean return raised to the best return of a path the
        tree holds from it to a terminal node (:meth:`_proven`)."""
        t, gamma = self.t, self.config.discount
        children, q, mean, visits, reward, value, solved, terminal, legal = self._in_use(
            "children",
            "child_q",
            "child_mean",
            "child_visits",
            "reward",
            "value",
            "solved",
            "terminal",
            "legal",
        )
        child, expanded = children.clamp(min=0), children != NONE
        for _ in range(self.config.max_depth):
            exact = at_children(reward, child) + gamma * at_children(value, child)
            into = expanded & at_children(solved, child)
            settled = (into | ~legal).all(-1) & into.any(-1) & ~solved
            if not _any(settled):
                break
            best = torch.where(into, exact, torch.full_like(exact, float("-inf"))).amax(-1)
            value.copy_(torch.where(settled, best, value))
            solved |= settled
        bound = self._proven(child, expanded, reward, terminal)
        q.copy_(torch.where(into, exact, torch.where(visits > 0, torch.maximum(mean, bound), q)))
        known = torch.where(into, q, torch.full_like(q, float("inf"))).flatten(1)
        torch.minimum(t["q_low"], known.amin(-1), out=t["q_low"])
        known = torch.where(into | (visits > 0), q, torch.full_like(q, float("-inf"))).flatten(1)
        torch.maximum(t["q_high"], known.amax(-1), out=t["q_high"])

    def _proven(self, child: Tensor, expanded: Tensor, reward: Tensor, terminal: Tensor) -> Tensor:
        """``[B, N, A]``: the best return along a path the tree holds from each edge (its
        `child` node where `expanded`) to a terminal node (-inf where the edge leads to none).
        The model is deterministic, so the path can be taken: a lower bound of the edge's Q
        that the mean of the returns lacks once walkers, kept out of a solved win, explore its
        siblings. Only terminal nodes end such a path: a depth-limit node's value is an
        estimate, and a best of many estimates is biased upwards."""
        gamma, low = self.config.discount, float("-inf")
        proven = torch.where(terminal, torch.zeros_like(reward), torch.full_like(reward, low))
        for _ in range(self.config.max_depth + 1):
            through = at_children(reward, child) + gamma * at_children(proven, child)
            through = torch.where(expanded, through, torch.full_like(through, low))
            raised = torch.where(terminal, proven, torch.maximum(proven, through.amax(-1)))
            if not _any(raised > proven):
                break
            proven = raised
        return through


def _seeds(seed: int | Tensor, batch: int, root: TensorDict) -> Tensor:
    if isinstance(seed, Tensor):
        return seed.to(device=root.device, dtype=torch.long).reshape(batch)
    return seed + torch.arange(batch, device=root.device)


def _most(count: Tensor, width: int) -> int:
    """On the CPU, the most walkers at one node (fewer virtual-visit slots to score); on an
    accelerator the wave's width (no sync)."""
    return int(count.max()) if count.device.type == "cpu" else width


def _any(mask: Tensor) -> bool:
    """On the CPU, whether any entry is set; on an accelerator assume so (no sync)."""
    return mask.device.type != "cpu" or bool(mask.any())


def _all(mask: Tensor) -> bool:
    """On the CPU, whether every entry is set; on an accelerator assume not (no sync)."""
    return mask.device.type == "cpu" and bool(mask.all())


def _finished(active: Tensor) -> bool:
    """On the CPU, whether no walk is active (cheap there, it saves iterations); on an
    accelerator never ask (it would synchronise the device)."""
    return active.device.type == "cpu" and not bool(active.any())


def _float(state: TensorDict) -> torch.dtype:
    floats = [t.dtype for t in state.values(True, True) if t.is_floating_point()]
    return floats[0] if floats else torch.float32
