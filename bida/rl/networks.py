"""The networks every algorithm builds: an MLP over the flattened observation.

``NetworkSpec`` is what a checkpoint stores to rebuild them (observation shape, number of
meta-actions, hidden sizes).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, OneHotCategorical, ProbabilisticActor, ValueOperator


@dataclass(frozen=True)
class NetworkSpec:
    obs_shape: tuple[int, ...]
    n_actions: int
    hidden_sizes: tuple[int, ...]

    @property
    def obs_features(self) -> int:
        return int(torch.Size(self.obs_shape).numel())


class ObservationMLP(nn.Module):
    """MLP on the observation ``[..., K + 1, F]`` flattened to ``[..., (K + 1) F]``."""

    def __init__(self, spec: NetworkSpec, out_features: int) -> None:
        super().__init__()
        self.obs_dims = len(spec.obs_shape)
        self.mlp = MLP(
            in_features=spec.obs_features,
            out_features=out_features,
            num_cells=list(spec.hidden_sizes),
            activation_class=nn.ReLU,
        )

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.mlp(observation.flatten(-self.obs_dims))


def make_actor(spec: NetworkSpec, action_spec: TensorSpec) -> ProbabilisticActor:
    """Categorical policy over the meta-actions (one-hot actions, log-probs recorded)."""
    logits = TensorDictModule(
        ObservationMLP(spec, spec.n_actions), in_keys=["observation"], out_keys=["logits"]
    )
    return ProbabilisticActor(
        logits,
        in_keys=["logits"],
        out_keys=["action"],
        spec=action_spec,
        distribution_class=OneHotCategorical,
        return_log_prob=True,
    )


def make_state_value(spec: NetworkSpec) -> ValueOperator:
    """V(s)."""
    return ValueOperator(ObservationMLP(spec, 1), in_keys=["observation"])


def make_action_value(spec: NetworkSpec) -> TensorDictModule:
    """Q(s, .) for every meta-action."""
    return TensorDictModule(
        ObservationMLP(spec, spec.n_actions), in_keys=["observation"], out_keys=["action_value"]
    )
