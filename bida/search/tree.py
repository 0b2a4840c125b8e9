"""The search tree as preallocated tensors: ``B`` roots, ``N`` nodes each, ``A`` actions.

mctx's layout in torch: node arrays ``[B, N]``, child (edge) arrays ``[B, N, A]`` and the model
states ``[B, N]`` in one TensorDict, so a simulation touches every root with a few gathers
``x[arange(B), index]``. Node 0 is the root; a node's index is its creation order; ``-1`` marks
"none" (the root's parent and action, a child that is not expanded yet).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, tensorclass
from torch import Tensor

from bida.memory import require_memory, row_bytes

NONE = -1


@tensorclass
class Tree:
    """Batch size ``[B]``. Edge statistics (``child_q``, ``child_visits``) are Q(s, a) and
    N(s, a) of eq. 10-16: Q is the mean of the returns backed up through the edge
    (``child_mean``), raised to the best return of a path the tree holds to a terminal node
    below it (the model is deterministic, so that path can be taken). ``value`` is a node's
    evaluation R when it was created (V_psi(s) or a rollout return; 0 at terminal nodes; the root's
    V_psi(s_0) for ``bida``), replaced by the exact value once the node is ``solved``: terminal,
    at the depth limit, or every edge leads to a solved child (then the best of
    ``r + gamma V(child)``, and those edges' Q are exact)."""

    states: TensorDict  # [B, N] model states
    parent: Tensor  # [B, N] long
    action: Tensor  # [B, N] long, the action from the parent
    level: Tensor  # [B, N] long, edges below the root (the depth of the node)
    reward: Tensor  # [B, N] reward of the edge into the node
    terminal: Tensor  # [B, N] bool
    solved: Tensor  # [B, N] bool, the node's value is known: no walker enters it again
    value: Tensor  # [B, N]
    children: Tensor  # [B, N, A] long
    child_visits: Tensor  # [B, N, A]
    child_q: Tensor  # [B, N, A]
    child_mean: Tensor  # [B, N, A] the mean of the returns backed up through the edge
    prior: Tensor  # [B, N, A], 0 on actions that are not legal
    legal: Tensor  # [B, N, A] bool, the model's distinct actions (see TransitionModel.legal)
    n_nodes: Tensor  # [B] long, nodes in use
    q_low: Tensor  # [B] smallest Q seen (normalisation)
    q_high: Tensor  # [B] largest Q seen

    @classmethod
    def empty(cls, root: TensorDict, nodes: int, actions: int, dtype: torch.dtype) -> Tree:
        """A tree holding only the roots (`root`, batch ``[B]``), room for `nodes` nodes."""
        b, dev = root.batch_size[0], root.device
        width = torch.finfo(dtype).bits // 8
        per_node = row_bytes(root) + 8 * 3 + width * 2 + 2 + actions * (8 + 4 * width + 1)
        require_memory("search.simulations", b * nodes * per_node, f"{b} trees of {nodes} nodes")
        states = root.unsqueeze(1).expand(b, nodes).clone()

        def full(shape, value, kind=dtype):
            return torch.full((b, *shape), value, dtype=kind, device=dev)

        return cls(
            states=states,
            parent=full((nodes,), NONE, torch.long),
            action=full((nodes,), NONE, torch.long),
            level=full((nodes,), 0, torch.long),
            reward=full((nodes,), 0.0),
            terminal=full((nodes,), False, torch.bool),
            solved=full((nodes,), False, torch.bool),
            value=full((nodes,), 0.0),
            children=full((nodes, actions), NONE, torch.long),
            child_visits=full((nodes, actions), 0.0),
            child_q=full((nodes, actions), 0.0),
            child_mean=full((nodes, actions), 0.0),
            prior=full((nodes, actions), 1.0 / actions),
            legal=full((nodes, actions), True, torch.bool),
            n_nodes=full((), 1, torch.long),
            q_low=full((), float("inf")),
            q_high=full((), float("-inf")),
            batch_size=[b],
            device=dev,
        )

    def size(self) -> tuple[Tensor, Tensor]:
        """Nodes in use (the root included) and the depth of the deepest, per root ``[B]``."""
        return self.n_nodes, self.level.amax(-1)

    def export(self, chosen: Tensor) -> TensorDict:
        """The tree of one decision for logging and recording: node states, parents, actions,
        node visits and Q (those of the edge into the node; the root's: all its visits and the
        visit-weighted mean Q), edge Q / N / prior, and the chosen root action ``[B]``.
        ``valid`` ``[B, N]`` marks the nodes in use (slots past ``n_nodes`` are scratch)."""
        b, nodes, actions = self.child_q.shape
        valid = torch.arange(nodes, device=self.n_nodes.device) < self.n_nodes[:, None]
        edge = self.parent.clamp(min=0) * actions + self.action.clamp(min=0)
        visits = self.child_visits.reshape(b, -1).gather(1, edge)
        q = self.child_q.reshape(b, -1).gather(1, edge)
        root_visits = self.child_visits[:, 0].sum(-1)
        visits[:, 0] = root_visits
        q[:, 0] = (self.child_visits[:, 0] * self.child_q[:, 0]).sum(-1) / root_visits.clamp(min=1)
        return TensorDict(
            {
                "states": self.states,
                "valid": valid,
                "parent": self.parent.masked_fill(~valid, NONE),
                "action": self.action.masked_fill(~valid, NONE),
                "level": self.level,
                "reward": self.reward,
                "terminal": self.terminal,
                "solved": self.solved,
                "visits": visits.masked_fill(~valid, 0),
                "q": q.masked_fill(~valid, 0),
                "value": self.value,
                "child_q": self.child_q,
                "child_visits": self.child_visits,
                "prior": self.prior,
                "legal": self.legal,
                "chosen": chosen,
            },
            batch_size=self.batch_size,
        )
