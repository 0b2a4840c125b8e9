"""The composed config of a method at the T's decision level on the batched world, for the
scripts beside it (``python scripts/<script>.py`` puts this folder on the import path)."""

from __future__ import annotations

from omegaconf import DictConfig

from bida.config import compose


def decision_config(method: str, vehicles: int, seed: int, checkpoint: str | None) -> DictConfig:
    """``method`` at ``+eval/cell=intersection_<vehicles>`` from ``eval.seed=seed``, on the
    networks of ``checkpoint`` (None: the shipped ones)."""
    overrides = [
        f"method={method}",
        "env=intersection",
        "env.backend=torch",
        "eval.closed_loop=false",
        f"+eval/cell=intersection_{vehicles}",
        f"eval.seed={seed}",
    ]
    return compose(overrides + ([f"checkpoint={checkpoint}"] if checkpoint else []))
