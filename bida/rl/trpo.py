"""TRPO (Schulman et al. 2015) for the categorical policy; TorchRL has none.

:class:`TRPOLoss` is a TorchRL ``LossModule``: the surrogate objective, the exact KL between the
policy that collected the batch and the current one, and the critic's loss. :class:`TRPO` is its
update: the natural-gradient direction by conjugate gradient on Fisher-vector products (double
backprop of the KL), scaled to the trust region, and a backtracking line search that accepts a
step only if the KL stays within ``max_kl`` and the surrogate improves. The value function is
fitted separately, by Adam on the GAE targets.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torch.nn.utils import parameters_to_vector, vector_to_parameters
from torchrl.data import TensorSpec
from torchrl.objectives import LossModule

from bida.rl.actor_critic import OnPolicyActorCritic
from bida.rl.configs import TRPOConfig
from bida.rl.minibatch import minibatches
from bida.rl.networks import NetworkSpec


def categorical_kl(old_logits: torch.Tensor, new_logits: torch.Tensor) -> torch.Tensor:
    """KL(old || new) of two categorical distributions given by logits, per row."""
    old_log_p = torch.log_softmax(old_logits, dim=-1)
    new_log_p = torch.log_softmax(new_logits, dim=-1)
    return (old_log_p.exp() * (old_log_p - new_log_p)).sum(-1)


def conjugate_gradient(
    matvec: Callable[[torch.Tensor], torch.Tensor], b: torch.Tensor, iterations: int
) -> torch.Tensor:
    """Approximate solution of ``A x = b`` for a symmetric positive-definite ``A`` given as
    `matvec`, by `iterations` steps of conjugate gradient from ``x = 0``."""
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = r @ r
    for _ in range(iterations):
        ap = matvec(p)
        alpha = rr / (p @ ap).clamp_min(1e-12)
        x += alpha * p
        r -= alpha * ap
        rr_new = r @ r
        if rr_new < 1e-10:
            break
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


class TRPOLoss(LossModule):
    """Surrogate ``-E[ratio * A]``, ``KL(pi_old || pi)`` and the critic's squared error.

    Reads ``observation``, ``action``, ``action_log_prob`` and ``logits`` (both recorded by the
    collecting policy), ``advantage`` and ``value_target``.
    """

    def __init__(self, actor, critic, normalize_advantage: bool = True) -> None:
        super().__init__()
        self.actor = actor
        self.critic = critic
        self.normalize_advantage = normalize_advantage

    def forward(self, td: TensorDictBase) -> TensorDict:
        dist = self.actor.get_dist(td.select("observation").clone(False))
        log_prob = dist.log_prob(td["action"])
        ratio = torch.exp(log_prob - td["action_log_prob"])
        advantage = td["advantage"].squeeze(-1)
        if self.normalize_advantage and advantage.numel() > 1:
            advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-6)
        surrogate = (ratio * advantage).mean()
        kl = categorical_kl(td["logits"], dist.logits).mean()
        value = self.critic(td.select("observation").clone(False))["state_value"]
        loss_critic = (value - td["value_target"]).pow(2).mean()
        return TensorDict(
            {"loss_objective": -surrogate, "kl": kl, "loss_critic": loss_critic}, batch_size=[]
        )


class TRPO(OnPolicyActorCritic):
    """The TRPO update over collected batches (same interface as :class:`bida.rl.ppo.PPO`)."""

    loss_keys = ["loss_objective", "kl", "step_fraction", "loss_critic"]

    def __init__(self, cfg: TRPOConfig, spec: NetworkSpec, action_spec: TensorSpec) -> None:
        super().__init__(cfg, spec, action_spec)
        self.loss = TRPOLoss(self.policy, self.critic)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr)

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        with torch.no_grad():
            self.advantage(batch)
        flat = batch.reshape(-1)
        stats = self.policy_step(flat)
        critic_loss, n = 0.0, 0
        for _ in range(self.cfg.critic_epochs):
            for minibatch in minibatches(flat, self.cfg.minibatch_size):
                loss = self.loss(minibatch)["loss_critic"]
                self.critic_optimizer.zero_grad()
                loss.backward()
                self.critic_optimizer.step()
                critic_loss, n = critic_loss + float(loss.detach()), n + 1
        stats["loss_critic"] = critic_loss / max(n, 1)
        return stats

    def policy_step(self, batch: TensorDictBase) -> dict[str, float]:
        """One trust-region step of the policy on `batch` (advantages already computed)."""
        cfg = self.cfg
        params = [p for p in self.policy.parameters() if p.requires_grad]
        loss = self.loss(batch)["loss_objective"]
        grad = parameters_to_vector(torch.autograd.grad(loss, params))

        def fisher_vector(v: torch.Tensor) -> torch.Tensor:
            kl = self.loss(batch)["kl"]
            grad_kl = parameters_to_vector(torch.autograd.grad(kl, params, create_graph=True))
            hvp = torch.autograd.grad(grad_kl @ v, params)
            return parameters_to_vector(hvp) + cfg.cg_damping * v

        direction = conjugate_gradient(fisher_vector, -grad, cfg.cg_iterations)
        curvature = direction @ fisher_vector(direction)
        full_step = direction * torch.sqrt(2 * cfg.max_kl / curvature.clamp_min(1e-12))
        old = parameters_to_vector(params).detach()
        stats = {"loss_objective": float(loss.detach()), "kl": 0.0, "step_fraction": 0.0}
        with torch.no_grad():
            for k in range(cfg.line_search_steps):
                fraction = cfg.line_search_decay**k
                vector_to_parameters(old + fraction * full_step, params)
                out = self.loss(batch)
                if float(out["kl"]) <= cfg.max_kl and float(out["loss_objective"]) < float(loss):
                    stats.update(
                        loss_objective=float(out["loss_objective"]),
                        kl=float(out["kl"]),
                        step_fraction=fraction,
                    )
                    break
            else:
                vector_to_parameters(old, params)
        return stats

    def state_dict(self) -> dict:
        return {
            "policy": self.policy.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
