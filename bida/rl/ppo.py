"""PPO with the clipped surrogate (TorchRL ``ClipPPOLoss``) and GAE, as in TorchRL's ppo example."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import TensorSpec
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from bida.rl.agent import PolicyNet, StateValueNet
from bida.rl.configs import PPOConfig
from bida.rl.minibatch import minibatches
from bida.rl.networks import NetworkSpec, make_actor, make_state_value


class PPO:
    """Advantages by GAE on each collected batch, then `epochs` passes of minibatch updates."""

    value_kind = "state_value"
    loss_keys = ["loss_objective", "loss_critic", "loss_entropy", "kl_approx"]

    def __init__(self, cfg: PPOConfig, spec: NetworkSpec, action_spec: TensorSpec) -> None:
        self.cfg, self.spec = cfg, spec
        self.policy = make_actor(spec, action_spec)
        self.critic = make_state_value(spec)
        self.advantage = GAE(
            gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=self.critic, average_gae=False
        )
        self.loss = ClipPPOLoss(
            self.policy,
            self.critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_coeff=cfg.entropy_coef,
            critic_coeff=cfg.critic_coef,
            loss_critic_type="l2",
            normalize_advantage=True,
        )
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr)

    random_frames = 0

    @property
    def frames_per_batch(self) -> int:
        return self.cfg.frames_per_batch

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        with torch.no_grad():
            self.advantage(batch)
        sums: dict[str, float] = {}
        n = 0
        for _ in range(self.cfg.epochs):
            for minibatch in minibatches(batch, self.cfg.minibatch_size):
                out = self.loss(minibatch)
                loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), self.cfg.max_grad_norm)
                self.optimizer.step()
                for key in self.loss_keys:
                    if key in out.keys():
                        sums[key] = sums.get(key, 0.0) + float(out[key].detach())
                n += 1
        return {key: value / n for key, value in sums.items()}

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])

    def export(self) -> dict[str, nn.Module]:
        return export_actor_critic(self.spec, self.policy, self.critic)


def export_actor_critic(spec: NetworkSpec, actor, critic) -> dict[str, nn.Module]:
    """Plain-module copies of an actor and a V(s) critic (see :mod:`bida.rl.agent`)."""
    policy, value = PolicyNet(spec), StateValueNet(spec)
    policy.logits.load_state_dict(actor.module[0].module.state_dict())
    value.value.load_state_dict(critic.module.state_dict())
    return {"policy": policy, "value": value}
