"""The networks every algorithm builds over the observation ``[..., K + 1, F]``.

``algo.network`` picks the torso: an MLP over the flattened observation, or an ego-attention
network over the observed road users (Leurent & Mercat 2019, "Social attention for autonomous
decision-making in dense traffic"), which sees the same road user alike in whichever row the
distance order puts it and ignores absent rows. ``NetworkSpec`` is what a checkpoint stores to
rebuild them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import StrEnum, auto

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, OneHotCategorical, ProbabilisticActor, ValueOperator


class Network(StrEnum):
    """The torso of the actor and critic networks (``algo.network``)."""

    mlp = auto()
    """an MLP over the flattened observation"""
    attention = auto()
    """ego attention over the observed road users, then an MLP"""


@dataclass(frozen=True)
class NetworkSpec:
    obs_shape: tuple[int, ...]
    n_actions: int
    hidden_sizes: tuple[int, ...]
    network: Network = Network.mlp
    attention_size: int = 64
    attention_heads: int = 4

    @property
    def obs_features(self) -> int:
        return int(torch.Size(self.obs_shape).numel())

    def meta(self) -> dict:
        """The JSON fields a checkpoint's ``meta.json`` keeps of it."""
        fields = dataclasses.asdict(self)
        return {**fields, "obs_shape": list(self.obs_shape), "network": str(self.network)}

    @classmethod
    def from_meta(cls, meta: dict) -> NetworkSpec:
        """The spec a ``meta.json`` describes (written before ``network``: an MLP)."""
        fields = {f.name: meta[f.name] for f in dataclasses.fields(cls) if f.name in meta}
        fields.update(obs_shape=tuple(meta["obs_shape"]), hidden_sizes=tuple(meta["hidden_sizes"]))
        network = Network(fields.pop("network", Network.mlp))
        return cls(**fields, network=network)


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


class EgoAttention(nn.Module):
    """Ego attention on the observation ``[..., K + 1, F]`` (row 0 the ego, column 0 presence).

    Every row is embedded by one shared MLP; the ego's embedding is the query of a multi-head
    attention over all present rows (the ego's included, so it is never empty); the attended
    vector, averaged with the ego's embedding, feeds an MLP with ``hidden_sizes``.
    """

    def __init__(self, spec: NetworkSpec, out_features: int) -> None:
        super().__init__()
        size, self.heads = spec.attention_size, spec.attention_heads
        if size % self.heads:
            raise ValueError(f"attention_size {size} is not a multiple of {self.heads} heads")
        features = spec.obs_shape[-1]
        self.embed = MLP(
            in_features=features,
            out_features=size,
            num_cells=[size],
            activation_class=nn.ReLU,
            activate_last_layer=True,
        )
        self.query = nn.Linear(size, size, bias=False)
        self.key = nn.Linear(size, size, bias=False)
        self.value = nn.Linear(size, size, bias=False)
        self.mix = nn.Linear(size, size, bias=False)
        self.decoder = MLP(
            in_features=size,
            out_features=out_features,
            num_cells=list(spec.hidden_sizes),
            activation_class=nn.ReLU,
        )

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        """``[..., N, size]`` -> ``[..., heads, N, size / heads]``."""
        return x.unflatten(-1, (self.heads, -1)).transpose(-2, -3)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        rows = self.embed(observation)
        ego = rows[..., 0, :]
        present = observation[..., 0] > 0.5
        present = torch.cat([torch.ones_like(present[..., :1]), present[..., 1:]], -1)
        query = self._split(self.query(ego).unsqueeze(-2))
        key, value = self._split(self.key(rows)), self._split(self.value(rows))
        scores = query @ key.transpose(-1, -2) / key.shape[-1] ** 0.5
        scores = scores.masked_fill(~present.unsqueeze(-2).unsqueeze(-2), float("-inf"))
        attended = (scores.softmax(-1) @ value).squeeze(-2).transpose(-1, -2).flatten(-2)
        return self.decoder((self.mix(attended) + ego) / 2)


TORSOS = {Network.mlp: ObservationMLP, Network.attention: EgoAttention}


def observation_network(spec: NetworkSpec, out_features: int) -> nn.Module:
    """The torso `spec` names, observation ``[..., K + 1, F]`` -> ``[..., out_features]``."""
    return TORSOS[Network(spec.network)](spec, out_features)


def make_actor(spec: NetworkSpec, action_spec: TensorSpec) -> ProbabilisticActor:
    """Categorical policy over the meta-actions (one-hot actions, log-probs recorded)."""
    logits = TensorDictModule(
        observation_network(spec, spec.n_actions), in_keys=["observation"], out_keys=["logits"]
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
    return ValueOperator(observation_network(spec, 1), in_keys=["observation"])


def make_action_value(spec: NetworkSpec) -> TensorDictModule:
    """Q(s, .) for every meta-action."""
    return TensorDictModule(
        observation_network(spec, spec.n_actions),
        in_keys=["observation"],
        out_keys=["action_value"],
    )
