"""Hyper-parameters of the three actor-critic algorithms (``algo=sac|ppo|trpo``) and of the
training run; each default is set here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum, auto

from bida.errors import require
from bida.rl.networks import Network


@dataclass
class AlgoConfig:
    """What every algorithm has: networks, optimiser, batch size of collection."""

    name: str = "sac"
    """the algorithm (each schema sets its own)"""
    network: Network = Network.mlp
    """the networks' torso: an MLP over the flattened observation, or ego attention over the
    observed road users (Leurent & Mercat 2019)"""
    hidden_sizes: list[int] = field(default_factory=lambda: [256, 256])
    """hidden layers of the MLP (after the attention layer with ``network=attention``)"""
    attention_size: int = 64
    """``network=attention``: width of the road users' embedding, queries, keys and values"""
    attention_heads: int = 4
    """``network=attention``: attention heads (``attention_size`` a multiple of them)"""
    lr: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.99
    """discount"""
    frames_per_batch: int = 1024
    """environment steps collected per update round"""
    random_frames: int = 0
    """environment steps with uniformly random actions before learning starts (SAC only)"""

    def __post_init__(self) -> None:
        require(len(self.hidden_sizes) >= 1, "hidden_sizes", "needs at least one layer")
        require(all(h > 0 for h in self.hidden_sizes), "hidden_sizes", "must be positive")
        require(self.attention_heads > 0, "attention_heads", "must be > 0")
        require(
            self.attention_size > 0 and self.attention_size % self.attention_heads == 0,
            "attention_size",
            f"must be a positive multiple of attention_heads ({self.attention_heads})",
        )
        require(self.frames_per_batch > 0, "frames_per_batch", "must be > 0")
        require(self.random_frames >= 0, "random_frames", "must be >= 0")
        require(
            math.isfinite(self.lr) and self.lr > 0, "lr", f"must be > 0 and finite, got {self.lr}"
        )
        require(0.0 <= self.gamma <= 1.0, "gamma", f"must be in [0, 1], got {self.gamma}")


@dataclass
class SACConfig(AlgoConfig):
    """Discrete SAC over the meta-actions (TorchRL ``DiscreteSACLoss``), after TorchRL's
    discrete_sac example; ``gamma`` and ``target_entropy_weight`` are what learned the highway
    here (docs/benchmarks.md)."""

    name: str = "sac"
    """the algorithm"""
    gamma: float = 0.95
    """discount; 0.99 let the soft value over-estimate on the highway"""
    batch_size: int = 256
    """transitions per gradient step, sampled from the replay buffer"""
    buffer_size: int = 100_000
    """replay buffer capacity [transitions]"""
    tau: float = 0.005
    """soft update rate of the target critics"""
    target_entropy_weight: float = 0.5
    """target entropy = 0.5 * log(#actions); 0.2 collapsed the policy"""
    alpha_init: float = 0.2
    """initial entropy temperature (learned)"""
    random_frames: int = 1000
    """environment steps with uniformly random actions before learning starts"""
    frames_per_batch: int = 256
    """collected per update round (32 scenes x 8 steps on the batched world)"""
    updates_per_frame: float = 0.25
    """gradient steps per environment step"""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.buffer_size > 0, "buffer_size", f"must be > 0, got {self.buffer_size}")
        require(
            0 < self.batch_size <= self.buffer_size,
            "batch_size",
            f"must be in (0, buffer_size = {self.buffer_size}], got {self.batch_size}",
        )
        require(0.0 < self.tau <= 1.0, "tau", f"must be in (0, 1], got {self.tau}")
        require(self.updates_per_frame > 0, "updates_per_frame", "must be > 0")


@dataclass
class OnPolicyConfig(AlgoConfig):
    """What PPO and TRPO share: GAE advantages on each batch their own policy collected, and
    minibatch passes over it."""

    gae_lambda: float = 0.95
    """GAE's lambda: bias (0) against variance (1) of the advantages"""
    minibatch_size: int = 256
    """transitions per minibatch of an update pass"""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0.0 <= self.gae_lambda <= 1.0, "gae_lambda", "must be in [0, 1]")
        require(self.minibatch_size > 0, "minibatch_size", "must be > 0")


@dataclass
class PPOConfig(OnPolicyConfig):
    """Clipped PPO with GAE (TorchRL ``ClipPPOLoss``)."""

    name: str = "ppo"
    """the algorithm"""
    epochs: int = 4
    """passes over each collected batch (actor and critic)"""
    clip_epsilon: float = 0.2
    """clip range of the probability ratio"""
    entropy_coef: float = 0.01
    """weight of the entropy bonus in the loss"""
    critic_coef: float = 0.5
    """weight of the critic's loss"""
    max_grad_norm: float = 0.5
    """gradients are clipped to this norm"""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0.0 < self.clip_epsilon < 1.0, "clip_epsilon", "must be in (0, 1)")
        require(self.epochs >= 1, "epochs", f"must be >= 1, got {self.epochs}")


@dataclass
class TRPOConfig(OnPolicyConfig):
    """TRPO: natural-gradient step by conjugate gradient under a KL limit, line search."""

    name: str = "trpo"
    """the algorithm"""
    max_kl: float = 0.01
    """KL limit of a policy step"""
    cg_iterations: int = 10
    """conjugate-gradient iterations for the step direction"""
    cg_damping: float = 0.1
    """damping added to the Fisher-vector products"""
    line_search_steps: int = 10
    """backtracking steps tried before the step is rejected"""
    line_search_decay: float = 0.5
    """the step shrinks by this at each backtracking step"""
    critic_epochs: int = 5
    """passes over each collected batch for the critic"""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.max_kl > 0, "max_kl", f"must be > 0, got {self.max_kl}")
        require(self.cg_iterations > 0, "cg_iterations", "must be > 0")
        require(0.0 < self.line_search_decay < 1.0, "line_search_decay", "must be in (0, 1)")
        require(self.critic_epochs >= 1, "critic_epochs", f"must be >= 1, got {self.critic_epochs}")


@dataclass
class TrainConfig:
    """The training run (``train=default|smoke``).

    `steps` counts environment steps (decisions) of experience, the paper's "update steps": SAC
    makes ``updates_per_frame`` gradient steps per environment step, PPO / TRPO one update per
    ``frames_per_batch`` environment steps.
    """

    steps: int = 100_000
    """the paper's budget: 100 000 update steps (environment steps of experience)"""
    num_envs: int | None = None
    """environments per collector step; null: world_batch on env.backend=torch, 1 on highway_env"""
    world_batch: int = 32
    """scenes the batched world steps at once when num_envs is null"""
    checkpoint_every: int = 5_000
    """steps between atomic checkpoints"""
    resume: bool = False
    """true: continue from the run dir's last checkpoint"""
    progress: bool = True
    """progress bar with steps/s and recent episode reward"""

    def __post_init__(self) -> None:
        require(self.steps > 0, "steps", f"must be > 0, got {self.steps}")
        require(self.num_envs is None or self.num_envs >= 1, "num_envs", "must be >= 1 or null")
        require(self.world_batch >= 1, "world_batch", "must be >= 1")
        require(self.checkpoint_every > 0, "checkpoint_every", "must be > 0")


class LoggerBackend(StrEnum):
    """Where training scalars go besides ``metrics.csv`` (``logger.backend=``)."""

    tensorboard = auto()
    """TorchRL's ``TensorboardLogger``: event files under ``<run dir>/logs/``"""
    csv = auto()
    """TorchRL's ``CSVLogger``: one file per scalar under ``<run dir>/logs/``"""
    none = auto()
    """``metrics.csv`` only"""


@dataclass
class LoggerConfig:
    """The training run's TorchRL logger (``metrics.csv`` is always written: resume and
    ``bida.plot curves`` read it)."""

    backend: LoggerBackend = LoggerBackend.tensorboard
    """tensorboard (``tensorboard --logdir <run dir>/logs``), csv, or none"""
    exp_name: str = "train"
    """the experiment's folder under ``<run dir>/logs/`` (a resumed run appends to it)"""

    def __post_init__(self) -> None:
        require(
            bool(self.exp_name) and "/" not in self.exp_name, "exp_name", "must be a folder name"
        )
