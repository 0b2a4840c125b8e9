"""The search as a TorchRL policy: a ``TensorDictModuleBase`` from each scene's state to a
decision, for ``env.rollout(policy)``, a ``Collector``, or any loop over TensorDicts.

It reads the scene under ``"scene"`` (a batched world's state, which
:class:`~bida.envs.world.env.WorldEnv` and :class:`~bida.envs.convert.transform.SceneState`
put there) and writes the one-hot ``"action"`` and the tree's statistics under ``"search"``.
The policy's networks, where it has them, are TorchRL modules queried through
:func:`~bida.search.policies.module_prior` / :func:`~bida.search.policies.module_value`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from bida.envs.world.env import SCENE_KEY
from bida.search.config import SearchConfig
from bida.search.models import TransitionModel
from bida.search.policies import Policy
from bida.search.search import SearchResult, search

STATISTICS = ("nodes", "depth", "visits", "value")
"""``("search", key)`` outputs: nodes in the tree (the root included), depth of its deepest node,
the root's edge visits ``[..., A]`` and the root's value."""


ROOT_SEED_KEY = "root_seed"
"""Optional input: each scene's root seed (an integer per scene), for callers that know which
episode and decision a scene is at, so that a decision does not depend on what the policy
decided before it."""


class SearchPolicy(TensorDictModuleBase):
    """One search per scene of the input's batch (any shape, one scene per entry), every call
    a decision. Each root's seed is the input's ``root_seed`` where given, else
    ``seed + decision * scenes + scene``, so a seeded run gives the same decisions every time."""

    def __init__(
        self, model: TransitionModel, config: SearchConfig, policy: Policy, seed: int = 0
    ) -> None:
        super().__init__()
        self.model, self.config, self.policy = model, config, policy
        self.in_keys = ["observation", SCENE_KEY]
        self.out_keys = ["action", *(("search", key) for key in STATISTICS)]
        self.seed, self.decisions = seed, 0
        self.last: SearchResult | None = None
        """the latest search (its trees for logging and recordings)"""

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        scenes = tensordict.get(SCENE_KEY).reshape(-1)
        count = scenes.batch_size[0]
        if ROOT_SEED_KEY in tensordict.keys():
            seeds = tensordict.get(ROOT_SEED_KEY).reshape(-1).long()
        else:
            seeds = self.seed + self.decisions * count + torch.arange(count)
        self.decisions += 1
        self.last = result = search(
            self.model, self.model.root(scenes), self.config, self.policy, seeds
        )
        nodes, depth = result.tree.size()
        actions = self.model.n_actions
        fields = {
            "action": torch.nn.functional.one_hot(result.action, actions),
            ("search", "nodes"): nodes,
            ("search", "depth"): depth,
            ("search", "visits"): result.tree.child_visits[:, 0],
            ("search", "value"): result.tree.value[:, 0],
        }
        for key, value in fields.items():
            tensordict.set(key, value.reshape(batch + value.shape[1:]).to(tensordict.device))
        return tensordict
