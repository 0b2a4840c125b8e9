"""Memory estimates checked before large allocations: a size that cannot fit stops the run
at start with the key that sets it, instead of growing until the kernel kills the process."""

from __future__ import annotations

import os
from pathlib import Path

from tensordict import TensorDictBase

from bida.errors import ConfigError

SHARE = 0.8
"""The part of the memory available now that one allocation may claim."""
SMALL = 256 * 2**20
"""Allocations below this are not checked (reading the kernel's figure costs more)."""


def available_bytes() -> int:
    """Memory available to new allocations (Linux's ``MemAvailable``, else all physical)."""
    meminfo = Path("/proc/meminfo")
    if meminfo.exists():
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def row_bytes(rows: TensorDictBase) -> int:
    """Bytes of one row (batch element) of `rows` (all of it if it has no batch dimension)."""
    total = sum(
        t.element_size() * t.numel() for t in rows.values(include_nested=True, leaves_only=True)
    )
    return total // max(rows.batch_size.numel(), 1)


def require_memory(key: str, needed: int, what: str) -> None:
    """A :class:`ConfigError` naming `key` if `needed` bytes (for `what`) will not fit."""
    if needed < SMALL:
        return
    free = available_bytes()
    if needed > SHARE * free:
        raise ConfigError(
            key,
            f"{what} needs ~{needed / 2**30:.1f} GiB, {free / 2**30:.1f} GiB are available: "
            f"lower {key}",
        )
