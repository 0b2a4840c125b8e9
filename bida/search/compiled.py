"""``search.compile``: the search's hot functions through ``torch.compile`` (inductor).

On a CPU a decision is bound by the count of small tensor operations (tens of thousands per
search, a few microseconds each), not by arithmetic; inductor fuses a function's elementwise
work into a few loops. Compiled here: the transition model's ``step`` and ``legal`` and the
interior selection, the functions a wave spends most of its time in. Shapes are dynamic, so one
graph serves every number of states a wave steps (sizes 0 and 1 aside, which torch
specialises). The first call of each compiles, once per process (inductor's on-disk cache
shortens it in later processes); results agree with the eager functions to float rounding.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

import torch

from bida.search.models.protocol import Root, TransitionModel

F = TypeVar("F", bound=Callable)


def _compile(function: F) -> F:
    """`function` compiled with dynamic shapes."""
    return torch.compile(function, dynamic=True)  # type: ignore[return-value]


compile_function = functools.cache(_compile)
""":func:`_compile`, one compiled wrapper per module-level function"""


def compile_model(model: TransitionModel) -> TransitionModel:
    """`model` with its ``step`` and ``legal`` compiled (set on the instance: bound methods
    are not cached, which would keep every model alive)."""
    model.step = _compile(model.step)  # type: ignore[method-assign]
    model.legal = _compile(model.legal)  # type: ignore[method-assign]
    return model


def inference_root(root: Root) -> Root:
    """`root` as inference tensors (copies; call under ``torch.inference_mode``), as the tree's
    node states are: a compiled graph is specialised on that, so a model step from the root
    and one from a node would each compile their own."""
    return Root(root.context.clone(), root.state.clone())
