"""Top-down drawing of a scenario's scene with matplotlib (lanes, vehicles, pedestrians)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

EGO_COLOR, SV_COLOR, PED_COLOR = "#2a9d8f", "#457b9d", "#e76f51"


def draw_scene(env, ax, window: tuple[float, float, float, float] | None = None) -> None:
    """Draw `env`'s road and road users on `ax` (x east, y south as in highway-env)."""
    road = env.road
    for _from, to_dict in road.network.graph.items():
        for _to, lanes in to_dict.items():
            for lane in lanes:
                s = np.linspace(0.0, lane.length, max(int(lane.length), 2))
                for side in (-1, 1):
                    edge = np.array([lane.position(x, side * lane.width_at(x) / 2) for x in s])
                    ax.plot(edge[:, 0], edge[:, 1], color="0.6", lw=0.6)
                centre = np.array([lane.position(x, 0.0) for x in s])
                ax.plot(centre[:, 0], centre[:, 1], color="0.85", lw=0.5, ls="--")
    for cw in getattr(env, "crosswalks", []):
        normal = np.array([-cw.direction[1], cw.direction[0]]) * cw.width / 2
        corners = [cw.start + normal, cw.end + normal, cw.end - normal, cw.start - normal]
        ax.add_patch(Polygon(corners, closed=True, fc="none", ec="0.3", hatch="//", lw=0.5))
    for vehicle in road.vehicles:
        color = EGO_COLOR if vehicle is env.vehicle else SV_COLOR
        ax.add_patch(Polygon(vehicle.polygon()[:4], closed=True, fc=color, ec="k", lw=0.5))
    for pedestrian in getattr(road, "pedestrians", []):
        ax.plot(*pedestrian.position, "o", color=PED_COLOR, ms=4)
    if window is not None:
        ax.set_xlim(window[0], window[1])
        ax.set_ylim(window[3], window[2])
    else:
        ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m] (south)")


def save_scene(env, path: str, window=None, title: str | None = None, size=(10, 4)) -> None:
    """Draw `env`'s scene into the PNG `path`."""
    fig, ax = plt.subplots(figsize=size)
    draw_scene(env, ax, window)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
