"""Rerun recordings of test episodes: one ``.rrd`` per episode, to watch in the viewer.

:mod:`~bida.recording.layout` holds the data a recording shows, :mod:`~bida.recording.recorder`
writes it, :mod:`~bida.recording.episode` records a search episode (kept out of this package's
namespace: it needs :mod:`bida.deciders`). ``python -m bida.recording --out x.rrd --png x.png
env=intersection`` records an MCTS episode through the planner + MPC and draws one decision.
"""

from bida.recording.layout import DecisionSnapshot
from bida.recording.recorder import Recorder, blueprint

__all__ = ["DecisionSnapshot", "Recorder", "blueprint"]
