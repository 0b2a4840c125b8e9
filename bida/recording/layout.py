"""What a recording shows, as plain data: the colors, the road users of a frame, the lanes, the
search tree laid out as a graph and the :class:`DecisionSnapshot` of a decision.

Shared by the Rerun recorder (:mod:`bida.recording.recorder`) and the static figure of a
decision (:mod:`bida.plot.decision`); it draws nothing itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.road import Road
from tensordict import TensorDict

EGO, VEHICLE, PEDESTRIAN = (40, 180, 60), (70, 120, 220), (220, 50, 50)
PLAN, HORIZON, CHOSEN, NODE = (255, 150, 0), (200, 0, 200), (230, 30, 30), (120, 120, 120)


@dataclass(frozen=True)
class RoadUsers:
    """The road users of one frame: ego first, then vehicles, then pedestrians."""

    ids: np.ndarray  # [n] stable within an episode; the ego is 0
    kinds: list[str]  # ego | vehicle | pedestrian
    centres: np.ndarray  # [n, 2]
    outlines: np.ndarray  # [n, 5, 2] closed oriented rectangles
    speeds: np.ndarray  # [n] [m/s]

    @property
    def labels(self) -> list[str]:
        names = [
            "ego" if k == "ego" else f"#{i}" for i, k in zip(self.ids, self.kinds, strict=True)
        ]
        return [f"{n} {3.6 * v:.0f} km/h" for n, v in zip(names, self.speeds, strict=True)]

    def colors(self) -> list[tuple[int, int, int]]:
        return [{"ego": EGO, "vehicle": VEHICLE, "pedestrian": PEDESTRIAN}[k] for k in self.kinds]


def outline(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    """The closed rectangle ``[5, 2]`` of a box centred at (x, y) along `heading`."""
    corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1], [1, 1]]) * [length / 2, width / 2]
    c, s = np.cos(heading), np.sin(heading)
    return corners @ np.array([[c, s], [-s, c]]) + [x, y]


def lane_lines(road: Road, spacing: float = 2.0) -> list[np.ndarray]:
    """Both sides of every lane of a highway-env road network, sampled every `spacing` m."""
    lines = []
    for lanes in (to for frm in road.network.graph.values() for to in frm.values()):
        for lane in lanes:
            s = np.linspace(0.0, lane.length, max(2, int(lane.length / spacing) + 1))
            for side in (-0.5, 0.5):
                lines.append(np.array([lane.position(si, side * lane.width_at(si)) for si in s]))
    return lines


@dataclass
class TreeLayout:
    """A search tree drawn as a graph: depth to the right, siblings ordered by action."""

    positions: np.ndarray  # [m, 2]
    parents: np.ndarray  # [m] index of the parent, -1 at the root
    actions: np.ndarray  # [m] the action from the parent, -1 at the root
    labels: list[str]
    chosen: np.ndarray  # [m] bool: the chosen root action's node
    q: np.ndarray  # [m]

    def edges(self) -> list[np.ndarray]:
        return [self.positions[[p, i]] for i, p in enumerate(self.parents) if p >= 0]


def tree_layout(export: TensorDict, action_names: dict[int, str] | None = None) -> TreeLayout:
    """Lay out ``Tree.export`` of one root (batch ``[]`` or ``[1]``): a node's y is the mean of
    its children's, leaves take consecutive rows in depth-first order by action."""
    if export.batch_dims:
        export = export[0]
    valid = export["valid"].numpy()
    parent = export["parent"].numpy()[valid]
    action = export["action"].numpy()[valid]
    depth = export["level"].numpy()[valid]
    visits, q = export["visits"].numpy()[valid], export["q"].numpy()[valid].astype(float)
    prior = export["prior"].numpy()
    chosen_action = int(export["chosen"])
    children: dict[int, list[int]] = {}
    for i in range(1, len(parent)):
        children.setdefault(int(parent[i]), []).append(i)
    y = np.zeros(len(parent))
    row = 0
    stack: list[tuple[int, bool]] = [(0, False)]
    while stack:  # post-order walk: children (by action) before their parent
        node, expanded = stack.pop()
        kids = sorted(children.get(node, []), key=lambda k: action[k])
        if not kids:
            y[node], row = row, row + 1
        elif expanded:
            y[node] = np.mean(y[kids])
        else:
            stack.append((node, True))
            stack.extend((k, False) for k in reversed(kids))
    names = action_names or {}
    labels = []
    for i in range(len(parent)):
        head = "root" if i == 0 else names.get(int(action[i]), f"a{action[i]}")
        p = "" if i == 0 else f" P{prior[parent[i], action[i]]:.2f}"
        labels.append(f"{head} N{int(visits[i])} Q{q[i]:.2f}{p}")
    return TreeLayout(
        positions=np.stack([depth.astype(float), y], axis=1),
        parents=parent.astype(int),
        actions=action.astype(int),
        labels=labels,
        chosen=(parent == 0) & (action == chosen_action),
        q=q,
    )


@dataclass
class DecisionSnapshot:
    """What a decision saw and did: the scene, the tree, the plan that followed."""

    time: float
    action: str
    users: RoadUsers
    lanes: list[np.ndarray]
    tree: TreeLayout | None
    plan: np.ndarray | None = None  # [T, 2]
