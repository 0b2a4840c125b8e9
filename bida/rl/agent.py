"""What a trained run gives its users: a TorchRL actor and value operator.

``load_agent(run_dir)`` rebuilds them from ``checkpoints/`` (weights loaded with
``weights_only=True``): an :class:`Agent` whose ``actor`` (``observation`` -> ``logits`` -> a
one-hot ``action``, greedy under ``ExplorationType.DETERMINISTIC``) goes into ``env.rollout`` or
a ``Collector`` as it is, and whose ``value`` writes ``state_value``. The checkpoint stores the
plain networks below (:class:`PolicyNet`, the value nets), which every algorithm exports.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import OneHot
from torchrl.modules import OneHotCategorical, ProbabilisticActor, ValueOperator

from bida.errors import require
from bida.rl.checkpoint import read_checkpoint, read_meta
from bida.rl.networks import NetworkSpec, observation_network


class PolicyNet(nn.Module):
    """pi(a | s): observation ``[..., K + 1, F]`` -> action probabilities ``[..., A]``."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.n_actions = spec.n_actions
        self.logits = observation_network(spec, spec.n_actions)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.logits(observation), dim=-1)


class StateValueNet(nn.Module):
    """V(s) fitted by the critic (PPO, TRPO): observation -> value ``[..., 1]``."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.value = observation_network(spec, 1)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.value(observation)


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
        return (log_pi.exp() * (q - self.log_alpha.exp() * log_pi)).sum(-1, keepdim=True)


VALUE_KINDS = {"state_value": StateValueNet, "soft_value": SoftValueNet}


def build_exported(spec: NetworkSpec, value_kind: str) -> tuple[PolicyNet, nn.Module]:
    return PolicyNet(spec), VALUE_KINDS[value_kind](spec)


class Agent(NamedTuple):
    """A trained run's networks as TorchRL modules (``actor, value = load_agent(run)``)."""

    actor: ProbabilisticActor
    """``observation`` -> ``logits`` -> one-hot ``action`` (sampled, or the mode under
    ``ExplorationType.DETERMINISTIC``)"""
    value: ValueOperator
    """``observation`` -> ``state_value`` ``[..., 1]`` (SAC: the soft value of its Q-networks)"""

    @classmethod
    def from_networks(cls, policy: PolicyNet, value: nn.Module) -> Agent:
        """The TorchRL modules around exported networks (their weights shared, not copied)."""
        logits = TensorDictModule(policy.logits, in_keys=["observation"], out_keys=["logits"])
        actor = ProbabilisticActor(
            logits,
            in_keys=["logits"],
            out_keys=["action"],
            spec=OneHot(policy.n_actions),
            distribution_class=OneHotCategorical,
        )
        return cls(actor, ValueOperator(value, in_keys=["observation"]))


def load_agent(
    run_dir: str | Path, device: str = "cpu", *, env: str | None = None, algo: str | None = None
) -> Agent:
    """The actor and value operator of a training run, in eval mode; a run trained on another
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
    return Agent.from_networks(policy.eval().to(device), value.eval().to(device))


def training_gamma(run_dir: str | Path) -> float | None:
    """The discount the run's value network was trained with (None: its checkpoint is older
    than the record)."""
    gamma = read_meta(Path(run_dir) / "checkpoints").get("gamma")
    return None if gamma is None else float(gamma)


def training_reward(run_dir: str | Path) -> dict[str, float] | None:
    """The reward's weights and constants (``reward.*``) the run was trained under (None: its
    checkpoint is older than the record)."""
    return read_meta(Path(run_dir) / "checkpoints").get("reward")
