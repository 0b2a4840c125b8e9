"""The search's settings (``conf/search/default.yaml`` documents each key), checked on creation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from bida.errors import require


@dataclass
class SearchConfig:
    """Budget, tree shape, selection constants and the decision rule of one search."""

    method: str = "bida"
    simulations: int = 100
    parallel: int = 16
    max_depth: int = 8
    c: float = 1.5
    ucb_c: float = 1.414
    gamma: float = 0.95
    rollout_horizon: int = 4
    normalize_q: bool = True
    decision: str = "visits"
    model_dt: float = 0.125

    METHODS: ClassVar[tuple[str, ...]] = ("bida", "mcts")
    DECISIONS: ClassVar[tuple[str, ...]] = ("visits", "q")

    def __post_init__(self) -> None:
        require(
            self.method in self.METHODS,
            "method",
            f"must be one of {', '.join(self.METHODS)}, got {self.method!r}",
        )
        require(self.simulations >= 1, "simulations", f"must be >= 1, got {self.simulations}")
        require(self.parallel >= 1, "parallel", f"must be >= 1, got {self.parallel}")
        require(self.max_depth >= 1, "max_depth", f"must be >= 1, got {self.max_depth}")
        require(self.c >= 0, "c", f"must be >= 0, got {self.c}")
        require(self.ucb_c >= 0, "ucb_c", f"must be >= 0, got {self.ucb_c}")
        require(0 <= self.gamma <= 1, "gamma", f"must be in [0, 1], got {self.gamma}")
        require(
            self.rollout_horizon >= 0,
            "rollout_horizon",
            f"must be >= 0, got {self.rollout_horizon}",
        )
        require(
            self.decision in self.DECISIONS,
            "decision",
            f"must be one of {', '.join(self.DECISIONS)}, got {self.decision!r}",
        )
        require(self.model_dt > 0, "model_dt", f"must be > 0, got {self.model_dt}")
