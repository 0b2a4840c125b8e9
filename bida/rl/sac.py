"""Discrete SAC over the meta-actions, in the layout of TorchRL's discrete_sac example."""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer, TensorSpec
from torchrl.objectives import DiscreteSACLoss, SoftUpdate
from torchrl.objectives.utils import distance_loss

from bida.rl.agent import PolicyNet, SoftValueNet
from bida.rl.configs import SACConfig
from bida.rl.networks import NetworkSpec, make_action_value, make_actor


class SharedQDiscreteSACLoss(DiscreteSACLoss):
    """TorchRL's ``DiscreteSACLoss`` with the twin Q-networks evaluated once on the batch's
    observations: the critic's loss takes them as they are, the actor's detached (TorchRL
    evaluates them a second time with detached parameters, the same values). The same losses
    and gradients (``tests/test_train.py`` compares them), one of the three Q-ensemble passes
    fewer. No priorities are written back (the replay buffer here is uniform)."""

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        weights = self._maybe_get_priority_weight(tensordict)
        target = self._compute_target(tensordict)
        observed = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        q = self._vmap_qnetworkN0(observed, self.qvalue_network_params)
        q = q.get(self.tensor_keys.action_value)  # [nets, B, A]
        action = tensordict.get(self.tensor_keys.action)
        action = action.expand(q.shape[0], *action.shape)
        if self.action_space == "categorical":
            chosen = q.gather(-1, action.unsqueeze(-1) if action.shape != q.shape else action)
            chosen = chosen.squeeze(-1)
        else:
            chosen = (q * action.to(torch.float)).sum(-1)
        loss_qvalue = distance_loss(
            chosen, target.expand_as(chosen), loss_function=self.loss_function
        ).sum(0)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            dist = self.actor_network.get_dist(tensordict.clone(False))
        prob, log_prob = dist.probs, dist.logits
        alpha = self._alpha
        loss_actor = (prob * (alpha * log_prob - q.detach().min(0)[0])).sum(-1)
        negative_entropy = (log_prob * prob).sum(-1).detach()
        reduce = lambda loss: self._reduce_loss(loss, tensordict=tensordict, weights=weights)  # noqa: E731
        return TensorDict(
            {
                "loss_actor": reduce(loss_actor),
                "loss_qvalue": reduce(loss_qvalue),
                "loss_alpha": reduce(self._alpha_loss(log_prob=negative_entropy)),
                "alpha": self._alpha,
                "entropy": -negative_entropy.mean(),
            },
            batch_size=[],
        )


class SAC:
    """``DiscreteSACLoss`` with twin Q-networks, soft target updates and a replay buffer.

    `update` stores a collected batch and runs ``updates_per_frame`` gradient steps per frame
    (a fraction < 1 suits the batched world, where frames are cheap)
    once ``random_frames`` frames are in the buffer.
    """

    value_kind = "soft_value"
    loss_keys = ["loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"]

    def __init__(self, cfg: SACConfig, spec: NetworkSpec, action_spec: TensorSpec) -> None:
        self.cfg, self.spec = cfg, spec
        self.policy = make_actor(spec, action_spec)
        self.loss = SharedQDiscreteSACLoss(
            self.policy, make_action_value(spec), **loss_settings(cfg, spec, action_spec)
        )
        self.loss.make_value_estimator(gamma=cfg.gamma)
        self.target_update = SoftUpdate(self.loss, tau=cfg.tau)
        self.optimizers = {
            "actor": torch.optim.Adam(
                list(self.loss.actor_network_params.flatten_keys().values()), lr=cfg.lr
            ),
            "critic": torch.optim.Adam(
                list(self.loss.qvalue_network_params.flatten_keys().values()), lr=cfg.lr
            ),
            "alpha": torch.optim.Adam([self.loss.log_alpha], lr=cfg.lr),
        }
        self.buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(cfg.buffer_size), batch_size=cfg.batch_size
        )

    @property
    def frames_per_batch(self) -> int:
        return self.cfg.frames_per_batch

    @property
    def random_frames(self) -> int:
        return self.cfg.random_frames

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        self.buffer.extend(batch.reshape(-1))
        if len(self.buffer) < self.cfg.random_frames:
            return {}
        sums: dict[str, float] = {}
        n = max(1, round(self.cfg.updates_per_frame * batch.numel()))
        for _ in range(n):
            out = self.loss(self.buffer.sample())
            for optimizer in self.optimizers.values():
                optimizer.zero_grad()
            (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
            for optimizer in self.optimizers.values():
                optimizer.step()
            self.target_update.step()
            for key in self.loss_keys:
                sums[key] = sums.get(key, 0.0) + float(out[key].detach())
        return {key: value / n for key, value in sums.items()}

    def state_dict(self) -> dict:
        """Networks, optimisers and the replay buffer (its storage, tensors only): a resumed
        run samples the transitions the uninterrupted one would."""
        return {
            "loss": self.loss.state_dict(),
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "buffer": _filled_part(self.buffer.state_dict()),
        }

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        for k, o in self.optimizers.items():
            o.load_state_dict(state["optimizers"][k])
        if "buffer" in state:  # checkpoints before the buffer was saved resume with it empty
            self.buffer.load_state_dict(_full_size(state["buffer"], self.cfg.buffer_size))

    def export(self) -> dict[str, nn.Module]:
        """The policy and the soft value V(s) as plain modules (see :mod:`bida.rl.agent`)."""
        actor = self.loss.actor_network_params["module", "0", "module"].flatten_keys(".")
        policy = PolicyNet(self.spec)
        policy.logits.load_state_dict(actor.detach().to_dict())
        value = SoftValueNet(self.spec, num_q=2)
        value.policy.load_state_dict(policy.state_dict())
        for i, net in enumerate(value.q):
            params = self.loss.qvalue_network_params[i]["module"].flatten_keys(".")
            net.load_state_dict(params.detach().to_dict())
        value.log_alpha.copy_(self.loss.log_alpha.detach())
        return {"policy": policy, "value": value}


def loss_settings(cfg: SACConfig, spec: NetworkSpec, action_spec: TensorSpec) -> dict:
    """The discrete SAC loss's settings besides its networks."""
    return {
        "action_space": action_spec,
        "num_actions": spec.n_actions,
        "num_qvalue_nets": 2,
        "loss_function": "l2",
        "target_entropy_weight": cfg.target_entropy_weight,
        "alpha_init": cfg.alpha_init,
        "delay_qvalue": True,
    }


def _filled_part(buffer_state: dict) -> dict:
    """A replay buffer's ``state_dict`` with its storage cut to the rows it holds (the rest is
    unwritten memory, up to ``buffer_size`` rows of it)."""
    storage = buffer_state["_storage"]
    if not storage.get("initialized"):
        return buffer_state
    rows = storage["_len"]
    cut = copy.copy(storage["_storage"])  # an OrderedDict whose _metadata holds the shapes
    for key, tensor in cut.items():
        cut[key] = tensor[:rows].clone()
    return {**buffer_state, "_storage": {**storage, "_storage": cut}}


def _full_size(buffer_state: dict, capacity: int) -> dict:
    """Undo :func:`_filled_part`: the storage back at `capacity` rows, the filled ones first."""
    storage = buffer_state["_storage"]
    if not storage.get("initialized"):
        return buffer_state
    full = copy.copy(storage["_storage"])
    for key, tensor in full.items():
        full[key] = torch.cat(
            [tensor, tensor.new_zeros((capacity - len(tensor), *tensor.shape[1:]))]
        )
    return {**buffer_state, "_storage": {**storage, "_storage": full}}
