"""One recorded decision as a static figure: the scene with the plan, and the search tree.

Drawn from a :class:`~bida.recording.layout.DecisionSnapshot`, the data the recorder logs to Rerun.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bida.recording.layout import CHOSEN, NODE, PLAN, DecisionSnapshot  # noqa: E402


def _rgb(color: tuple[int, int, int]) -> tuple[float, ...]:
    return tuple(c / 255 for c in color)


def draw_decision(snapshot: DecisionSnapshot, path: Path, window: float = 60.0) -> None:
    """Scene (road users, planned trajectory) left, search tree right; written to `path`."""
    fig, (scene, tree) = plt.subplots(1, 2, figsize=(14, 6), width_ratios=[1, 1.3])
    for line in snapshot.lanes:
        scene.plot(line[:, 0], line[:, 1], color="0.7", lw=0.6)
    users = snapshot.users
    for box, color, label in zip(users.outlines, users.colors(), users.labels, strict=True):
        scene.fill(box[:, 0], box[:, 1], color=_rgb(color), alpha=0.8)
        scene.annotate(label, box[:4].mean(0), fontsize=6, ha="center", va="bottom")
    if snapshot.plan is not None:
        scene.plot(snapshot.plan[:, 0], snapshot.plan[:, 1], color=_rgb(PLAN), lw=2, label="plan")
        scene.legend(loc="upper right", fontsize=8)
    ego = users.centres[0]
    scene.set_xlim(ego[0] - window, ego[0] + window)
    scene.set_ylim(ego[1] + window * 0.6, ego[1] - window * 0.6)  # highway-env's y points down
    scene.set_aspect("equal")
    scene.set_title(f"t = {snapshot.time:.1f} s: {snapshot.action}")
    if snapshot.tree is not None:
        layout = snapshot.tree
        for edge in layout.edges():
            tree.plot(edge[:, 0], edge[:, 1], color=_rgb(NODE), lw=0.6)
        for i in np.flatnonzero(layout.chosen):
            tree.plot(*layout.positions[[0, i]].T, color=_rgb(CHOSEN), lw=2.5)
        dots = tree.scatter(*layout.positions.T, c=layout.q, cmap="viridis", s=25, zorder=3)
        fig.colorbar(dots, ax=tree, label="Q")
        shallow = layout.positions[:, 0] <= 1
        for (x, y), label in zip(
            layout.positions[shallow], np.array(layout.labels)[shallow], strict=True
        ):
            tree.annotate(label, (x, y), fontsize=7, xytext=(4, 2), textcoords="offset points")
        tree.set_xlabel("depth")
        tree.set_yticks([])
        tree.set_title(f"search tree: {len(layout.labels)} nodes, chosen action in red")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
