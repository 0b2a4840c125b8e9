"""PPO with the clipped surrogate (TorchRL ``ClipPPOLoss``) and GAE, as in TorchRL's ppo example."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import TensorSpec
from torchrl.objectives import ClipPPOLoss

from bida.rl.actor_critic import OnPolicyActorCritic
from bida.rl.configs import PPOConfig
from bida.rl.minibatch import minibatches
from bida.rl.networks import NetworkSpec


class PPO(OnPolicyActorCritic):
    """Advantages by GAE on each collected batch, then `epochs` passes of minibatch updates."""

    loss_keys = ["loss_objective", "loss_critic", "loss_entropy", "kl_approx"]

    def __init__(self, cfg: PPOConfig, spec: NetworkSpec, action_spec: TensorSpec) -> None:
        super().__init__(cfg, spec, action_spec)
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
