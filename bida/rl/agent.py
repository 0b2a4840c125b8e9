"""What a trained run gives the search: plain torch modules, observation -> probabilities / value.

``load_agent(run_dir)`` rebuilds them from ``checkpoints/`` (weights loaded with
``weights_only=True``); nothing of the training stack is needed to use them.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from bida.errors import require
from bida.rl.checkpoint import read_checkpoint
from bida.rl.networks import NetworkSpec, observation_network


class PolicyNet(nn.Module):
    """pi(a | s): observation ``[..., K + 1, F]`` -> action probabilities ``[..., A]``."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.logits = observation_network(spec, spec.n_actions)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.logits(observation), dim=-1)


class StateValueNet(nn.Module):
    """V(s) fitted by the critic (PPO, TRPO): observation -> value ``[...]``."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.value = observation_network(spec, 1)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.value(observation).squeeze(-1)


class SoftValueNet(nn.Module):
    """SAC's soft state value: V(s) = sum_a pi(a|s) (min_i Q_i(s, a) - alpha log pi(a|s))."""

    def __init__(self, spec: NetworkSpec, num_q: int = 2) -> None:
        super().__init__()
        self.policy = PolicyNet(spec)
        self.q = nn.ModuleList(observation_network(spec, spec.n_actions) for _ in range(num_q))
        self.register_buffer("log_alpha", torch.zeros(()))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        logits = self.policy.logits(observation)
        log_pi = torch.log_softmax(logits, dim=-1)
        q = torch.stack([net(observation) for net in self.q]).amin(0)
        return (log_pi.exp() * (q - self.log_alpha.exp() * log_pi)).sum(-1)


VALUE_KINDS = {"state_value": StateValueNet, "soft_value": SoftValueNet}


def build_exported(spec: NetworkSpec, value_kind: str) -> tuple[PolicyNet, nn.Module]:
    return PolicyNet(spec), VALUE_KINDS[value_kind](spec)


def load_agent(
    run_dir: str | Path, device: str = "cpu", *, env: str | None = None, algo: str | None = None
) -> tuple[PolicyNet, nn.Module]:
    """The policy and value networks of a training run, in eval mode; a run trained on another
    scenario than `env`, or by another algorithm than `algo` (where given), is a ConfigError."""
    ckpt = read_checkpoint(Path(run_dir) / "checkpoints", device=device)
    meta = ckpt["meta"]
    for key, wanted in (("env", env), ("algo", algo)):
        require(
            wanted is None or meta.get(key) == wanted,
            "checkpoint",
            f"{run_dir} was trained with {key}={meta.get(key)}, this run needs {key}={wanted}",
        )
    spec = NetworkSpec.from_meta(meta)
    policy, value = build_exported(spec, meta["value_kind"])
    policy.load_state_dict(ckpt["export"]["policy"])
    value.load_state_dict(ckpt["export"]["value"])
    return policy.eval().to(device), value.eval().to(device)
