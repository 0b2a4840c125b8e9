"""The process's compute threads: one policy for every entry point (``runtime.threads``).

torch's intra-op pool spins and waits for all its threads at every parallel operation, so a
process with as many threads as cores slows down many times over as soon as another process
keeps one core busy (docs/benchmarks.md, "Threads under load"). The policy sizes the pool to the
cores this process may use divided by the jobs that run beside it, and sets the OpenMP / MKL
variables too, so that worker processes started afterwards inherit the same count.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from bida.errors import require

THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass
class RuntimeConfig:
    """How this process computes (``runtime.*``)."""

    threads: int | None = None
    """intra-op threads (torch, OpenMP, MKL); null: ``OMP_NUM_THREADS`` where the environment
    sets it, else the usable cores divided by the jobs that run at once (a joblib launcher's
    n_jobs, else 1), at least 1"""

    def __post_init__(self) -> None:
        require(self.threads is None or self.threads >= 1, "threads", "must be >= 1 or null")


def usable_cores() -> int:
    """The cores this process may run on (its affinity, which Slurm and taskset narrow)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def default_threads(jobs: int) -> int:
    """The usable cores shared among `jobs` processes that run at once, at least 1 each."""
    return max(1, usable_cores() // max(1, jobs))


def resolve_threads(configured: int | None, jobs: int) -> int:
    """`configured` if set, else a valid ``OMP_NUM_THREADS`` (the user's, or a launcher's for
    its workers), else :func:`default_threads`."""
    if configured is not None:
        return configured
    exported = os.environ.get("OMP_NUM_THREADS", "")
    if exported.isdigit() and int(exported) >= 1:
        return int(exported)
    return default_threads(jobs)


def apply_threads(threads: int) -> None:
    """Size torch's pool to `threads` and export it for the worker processes started later."""
    for name in THREAD_VARIABLES:
        os.environ[name] = str(threads)
    torch.set_num_threads(threads)
