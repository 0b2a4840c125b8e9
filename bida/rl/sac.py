"""Discrete SAC over the meta-actions, in the layout of TorchRL's discrete_sac example."""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torch.func import functional_call
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer, TensorSpec
from torchrl.objectives import DiscreteSACLoss, SoftUpdate
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value.functional import td0_return_estimate

from bida.rl.agent import PolicyNet, SoftValueNet
from bida.rl.configs import SACConfig
from bida.rl.networks import NetworkSpec, make_action_value, make_actor


class SharedQDiscreteSACLoss(DiscreteSACLoss):
    """TorchRL's ``DiscreteSACLoss`` with each network evaluated once per input: Q(s) shared by
    the critic's loss and the actor's (detached there; TorchRL evaluates it a second time with
    detached parameters, the same values), the targets' Q(s') and the actor on s and s'; on
    tensors, the twin critics called one by one (a CPU's matrix products are faster than the
    batched ones vmap makes). The same losses and gradients (``tests/test_train.py`` compares
    them on real transitions), for the settings SAC uses here: one-hot actions, TD(0) targets
    (``make_value_estimator``'s default), mean reduction, no priorities written back (the
    replay buffer is uniform)."""

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        key = self.qvalue_network.in_keys[0]
        observation, next_observation = tensordict.get(key), tensordict.get(("next", key))
        # the actor's module holds the loss's actor parameters themselves (TorchRL stores one
        # network's parameters without a copy), so it is called as it is
        actor = self.actor_network.module[0].module
        q = self._each_critic(self.qvalue_network_params, observation)
        log_prob = actor(observation).log_softmax(-1)
        alpha = self._alpha
        with torch.no_grad():
            next_q = self._each_critic(self.target_qvalue_network_params, next_observation)
            next_prob = actor(next_observation).softmax(-1)
            next_log_prob = torch.log(torch.where(next_prob == 0, 1e-8, next_prob))
            next_value = next_prob * (next_q.min(0)[0] - alpha * next_log_prob)
            target = td0_return_estimate(
                self.value_estimator.gamma,
                next_value.sum(-1, keepdim=True),
                tensordict.get(("next", self.tensor_keys.reward)),
                terminated=tensordict.get(("next", self.tensor_keys.terminated)),
            ).squeeze(-1)
        chosen = (q * tensordict.get(self.tensor_keys.action).to(q.dtype)).sum(-1)
        loss_qvalue = distance_loss(
            chosen, target.expand_as(chosen), loss_function=self.loss_function
        ).sum(0)
        prob = log_prob.softmax(-1)
        loss_actor = (prob * (alpha * log_prob - q.detach().min(0)[0])).sum(-1)
        negative_entropy = (log_prob * prob).sum(-1).detach()
        return TensorDict(
            {
                "loss_actor": loss_actor.mean(),
                "loss_qvalue": loss_qvalue.mean(),
                "loss_alpha": self._alpha_loss(log_prob=negative_entropy).mean(),
                "alpha": alpha,
                "entropy": -negative_entropy.mean(),
            },
            batch_size=[],
        )

    def _each_critic(self, params: TensorDictBase, observation: torch.Tensor) -> torch.Tensor:
        """Q(s, .) of every critic in the stacked `params`, ``[nets, B, A]``: one call per
        critic (matrix products are faster than the batched ones vmap makes on a CPU)."""
        torso, stacked = self.qvalue_network.module, _torso_params(params["module"])
        nets = zip(*(p.unbind(0) for p in stacked.values()), strict=True)  # one grad node each
        return torch.stack(
            [
                functional_call(torso, dict(zip(stacked, net, strict=True)), (observation,))
                for net in nets
            ]
        )


def _torso_params(params: TensorDictBase) -> dict[str, torch.Tensor]:
    """A network's parameters by the names ``functional_call`` takes."""
    return dict(params.flatten_keys(".").items())


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` (the targets initialised from the sources, then moved towards
    them by `tau` a step) with each step one ``_foreach_lerp_`` over the parameter tensors,
    listed once, instead of a lerp over TensorDicts: the same arithmetic, without their
    overhead. The loss's parameters are updated in place (optimisers, ``load_state_dict``),
    so the lists stay theirs."""

    def __init__(self, loss_module: DiscreteSACLoss, tau: float) -> None:
        super().__init__(loss_module, tau=tau)
        self._target_tensors, self._source_tensors = [], []
        for name in self._target_names:
            targets = getattr(loss_module, name).flatten_keys()
            sources = getattr(loss_module, name.removeprefix("target_")).flatten_keys()
            for key, target in targets.items():
                self._target_tensors.append(target.data)
                self._source_tensors.append(sources[key].data)

    def step(self) -> None:
        torch._foreach_lerp_(self._target_tensors, self._source_tensors, 1 - self.eps)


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
        self.target_update = ForeachSoftUpdate(self.loss, tau=cfg.tau)
        # one Adam, a parameter group each for the actor, the critics and the temperature (the
        # same updates as three Adams, one step call); fused: one kernel per group
        self.optimizer = torch.optim.Adam(
            [
                {"params": list(self.loss.actor_network_params.flatten_keys().values())},
                {"params": list(self.loss.qvalue_network_params.flatten_keys().values())},
                {"params": [self.loss.log_alpha]},
            ],
            lr=cfg.lr,
            fused=True,
        )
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
        # the round's n batches in one draw (uniform with replacement, as n draws would be:
        # the buffer does not change during the round), one storage gather instead of n
        samples = self.buffer.sample(n * self.cfg.batch_size).split(self.cfg.batch_size)
        for sample in samples:
            out = self.gradient_step(sample)
            for key in self.loss_keys:
                sums[key] = sums.get(key, 0.0) + float(out[key].detach())
        return {key: value / n for key, value in sums.items()}

    def gradient_step(self, sample: TensorDictBase) -> TensorDictBase:
        """One step of the actor, the critics and the temperature on `sample`, then the soft
        update of the target critics; the losses."""
        out = self.loss(sample)
        self.optimizer.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        self.optimizer.step()
        self.target_update.step()
        return out

    def state_dict(self) -> dict:
        """Networks, optimisers and the replay buffer (its storage, tensors only): a resumed
        run samples the transitions the uninterrupted one would."""
        return {
            "loss": self.loss.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": _filled_part(self.buffer.state_dict()),
        }

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        if "optimizers" in state:  # checkpoints of three Adams, one per group
            state = {**state, "optimizer": _one_optimizer(state["optimizers"])}
        self.optimizer.load_state_dict(state["optimizer"])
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


def _one_optimizer(states: dict[str, dict]) -> dict:
    """The ``state_dict`` of one optimiser with a parameter group per optimiser of `states`
    (actor, critic, alpha: the order of :class:`SAC`'s groups), parameters renumbered."""
    merged: dict = {"state": {}, "param_groups": []}
    offset = 0
    for name in ("actor", "critic", "alpha"):
        (group,) = states[name]["param_groups"]
        merged["param_groups"].append({**group, "params": [offset + i for i in group["params"]]})
        merged["state"].update({offset + i: v for i, v in states[name]["state"].items()})
        offset += len(group["params"])
    return merged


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
