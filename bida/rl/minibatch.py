"""Shuffled minibatches of a flat batch (the on-policy algorithms' epochs)."""

from __future__ import annotations

from collections.abc import Iterator

import torch
from tensordict import TensorDictBase


def minibatches(batch: TensorDictBase, size: int) -> Iterator[TensorDictBase]:
    """`batch` flattened and split into shuffled chunks of at most `size` rows."""
    flat = batch.reshape(-1)
    order = torch.randperm(flat.shape[0])
    for start in range(0, flat.shape[0], size):
        yield flat[order[start : start + size]]
