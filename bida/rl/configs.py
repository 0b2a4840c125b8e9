"""Hyper-parameters of the three actor-critic algorithms (``conf/algo/*.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from bida.errors import require


@dataclass
class AlgoConfig:
    """What every algorithm has: networks, optimiser, batch size of collection.

    `random_frames`: environment steps with uniformly random actions before learning starts;
    only the off-policy SAC uses them (PPO and TRPO learn from their own policy's actions).
    """

    name: str = "sac"
    hidden_sizes: list[int] = field(default_factory=lambda: [256, 256])
    lr: float = 3e-4
    gamma: float = 0.99
    frames_per_batch: int = 1024
    random_frames: int = 0

    def __post_init__(self) -> None:
        require(all(h > 0 for h in self.hidden_sizes), "hidden_sizes", "must be positive")
        require(self.frames_per_batch > 0, "frames_per_batch", "must be > 0")
        require(self.random_frames >= 0, "random_frames", "must be >= 0")
        require(self.lr > 0, "lr", f"must be > 0, got {self.lr}")
        require(0.0 <= self.gamma <= 1.0, "gamma", f"must be in [0, 1], got {self.gamma}")


@dataclass
class SACConfig(AlgoConfig):
    """Discrete SAC (TorchRL ``DiscreteSACLoss``), after TorchRL's discrete_sac example.

    ``gamma`` 0.95 and ``target_entropy_weight`` 0.5 (instead of 0.99 / 0.2) are what learned
    the highway here: with the latter the policy's entropy collapsed and its soft value
    over-estimated (docs/benchmarks.md)."""

    name: str = "sac"
    gamma: float = 0.95
    batch_size: int = 256
    buffer_size: int = 100_000
    tau: float = 0.005
    target_entropy_weight: float = 0.5
    alpha_init: float = 0.2
    random_frames: int = 1000
    frames_per_batch: int = 8
    updates_per_frame: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.batch_size > 0, "batch_size", "must be > 0")
        require(0.0 < self.tau <= 1.0, "tau", f"must be in (0, 1], got {self.tau}")
        require(self.updates_per_frame > 0, "updates_per_frame", "must be > 0")


@dataclass
class PPOConfig(AlgoConfig):
    """Clipped PPO with GAE (TorchRL ``ClipPPOLoss``)."""

    name: str = "ppo"
    epochs: int = 4
    minibatch_size: int = 256
    clip_epsilon: float = 0.2
    gae_lambda: float = 0.95
    entropy_coef: float = 0.01
    critic_coef: float = 0.5
    max_grad_norm: float = 0.5

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0.0 < self.clip_epsilon < 1.0, "clip_epsilon", "must be in (0, 1)")
        require(0.0 <= self.gae_lambda <= 1.0, "gae_lambda", "must be in [0, 1]")


@dataclass
class TRPOConfig(AlgoConfig):
    """TRPO: natural-gradient step by conjugate gradient under a KL limit, line search."""

    name: str = "trpo"
    max_kl: float = 0.01
    cg_iterations: int = 10
    cg_damping: float = 0.1
    line_search_steps: int = 10
    line_search_decay: float = 0.5
    gae_lambda: float = 0.95
    critic_epochs: int = 5
    minibatch_size: int = 256

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.max_kl > 0, "max_kl", f"must be > 0, got {self.max_kl}")
        require(self.cg_iterations > 0, "cg_iterations", "must be > 0")
        require(0.0 < self.line_search_decay < 1.0, "line_search_decay", "must be in (0, 1)")


@dataclass
class TrainConfig:
    """The training run (``conf/train/*.yaml``).

    `steps` counts environment steps (decisions) of experience, the paper's "update steps": SAC
    makes ``updates_per_frame`` gradient steps per environment step, PPO / TRPO one update per
    ``frames_per_batch`` environment steps.
    """

    steps: int = 100_000
    num_envs: int | None = None
    world_batch: int = 32
    checkpoint_every: int = 5_000
    resume: bool = False
    progress: bool = True
    torch_threads: int = 1

    def __post_init__(self) -> None:
        require(self.steps > 0, "steps", f"must be > 0, got {self.steps}")
        require(self.torch_threads >= 1, "torch_threads", "must be >= 1")
        require(self.num_envs is None or self.num_envs >= 1, "num_envs", "must be >= 1 or null")
        require(self.world_batch >= 1, "world_batch", "must be >= 1")
        require(self.checkpoint_every > 0, "checkpoint_every", "must be > 0")
