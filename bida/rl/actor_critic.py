"""What PPO and TRPO share: an actor, a V(s) critic, GAE, and their export."""

from __future__ import annotations

from torch import nn
from torchrl.data import TensorSpec
from torchrl.objectives.value import GAE

from bida.rl.agent import PolicyNet, StateValueNet
from bida.rl.networks import NetworkSpec, make_actor, make_state_value


class OnPolicyActorCritic:
    """Base of the on-policy updaters: they learn from each batch their own policy collected."""

    value_kind = "state_value"
    random_frames = 0

    def __init__(self, cfg, spec: NetworkSpec, action_spec: TensorSpec) -> None:
        self.cfg, self.spec = cfg, spec
        self.policy = make_actor(spec, action_spec)
        self.critic = make_state_value(spec)
        self.advantage = GAE(
            gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=self.critic, average_gae=False
        )

    @property
    def frames_per_batch(self) -> int:
        return self.cfg.frames_per_batch

    def export(self) -> dict[str, nn.Module]:
        """Plain-module copies of the actor and the critic (see :mod:`bida.rl.agent`)."""
        policy, value = PolicyNet(self.spec), StateValueNet(self.spec)
        policy.logits.load_state_dict(self.policy.module[0].module.state_dict())
        value.value.load_state_dict(self.critic.module.state_dict())
        return {"policy": policy, "value": value}
