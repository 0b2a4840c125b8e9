"""bida: bi-level interaction decision-making for autonomous vehicles."""

import os

# OpenMP threads that wait for work sleep instead of spinning. It must be set before torch loads
# its OpenMP runtime (so here, before any of bida's modules import torch): with spinning
# threads, a process whose pool spans every core runs 4x slower as soon as another process
# keeps one core busy; with sleeping ones it keeps 0.85 of its quiet rate and loses nothing
# when quiet (docs/benchmarks.md, "Threads under load"). A value the user set is kept.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
