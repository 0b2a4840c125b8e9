"""Reference paths for Frenet-frame planning: lane centrelines sampled as polylines.

A :class:`ReferencePath` holds arc length ``s``, position, heading and curvature of a centreline
built from highway-env lanes (one lane on the highway, the ego's route of three lanes at the T).
Frenet coordinates follow highway-env's lanes: ``d`` is the offset along the lateral direction
``(-sin psi, cos psi)`` that ``lane.position(s, d)`` uses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane


@dataclass(frozen=True)
class ReferencePath:
    """A centreline: samples of ``s`` [m], ``x``, ``y`` [m], ``heading`` (unwrapped) [rad] and
    ``curvature`` [1/m], all of one length, ``s`` increasing."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray

    @classmethod
    def from_lanes(cls, lanes: Sequence[AbstractLane], spacing: float) -> ReferencePath:
        """The lanes' centrelines joined end to end, sampled every `spacing` metres or less."""
        xs, ys, headings, lengths = [], [], [], []
        offset = 0.0
        for k, lane in enumerate(lanes):
            count = max(int(np.ceil(lane.length / spacing)), 1)
            local = np.linspace(0.0, lane.length, count + 1)[(1 if k else 0) :]
            points = np.array([lane.position(s, 0.0) for s in local])
            xs.append(points[:, 0])
            ys.append(points[:, 1])
            headings.append(np.array([lane.heading_at(s) for s in local]))
            lengths.append(offset + local)
            offset += lane.length
        s = np.concatenate(lengths)
        heading = np.unwrap(np.concatenate(headings))
        return cls(s, np.concatenate(xs), np.concatenate(ys), heading, np.gradient(heading, s))

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def sample(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading, curvature) at arc lengths `s` of any shape (clamped to the path)."""
        s = np.asarray(s, dtype=float)
        x, y, heading, curvature = (
            np.interp(s.ravel(), self.s, v).reshape(s.shape)
            for v in (self.x, self.y, self.heading, self.curvature)
        )
        return x, y, heading, curvature

    def to_cartesian(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions at Frenet coordinates (s, d) of matching shapes."""
        x, y, heading, _ = self.sample(s)
        return x - d * np.sin(heading), y + d * np.cos(heading)

    def project(self, x: float, y: float) -> tuple[float, float]:
        """Frenet coordinates (s, d) of the point (x, y): its foot on the nearest segment."""
        s, d = self.project_points(np.array([x], dtype=float), np.array([y], dtype=float))
        return float(s[0]), float(d[0])

    def project_points(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Frenet coordinates (s, d) ``[M]`` of the points (x, y) ``[M]``, all at once."""
        px, py = self.x[:-1], self.y[:-1]
        ex, ey = np.diff(self.x), np.diff(self.y)
        seg2 = np.maximum(ex**2 + ey**2, 1e-12)
        x, y = x[:, None], y[:, None]
        u = np.clip(((x - px) * ex + (y - py) * ey) / seg2, 0.0, 1.0)  # [M, segments]
        fx, fy = px + u * ex, py + u * ey
        k = np.argmin((x - fx) ** 2 + (y - fy) ** 2, axis=1)
        rows = np.arange(len(k))
        s = self.s[k] + u[rows, k] * (self.s[k + 1] - self.s[k])
        _, _, heading, _ = self.sample(s)
        x, y = x[:, 0], y[:, 0]
        d = -(x - fx[rows, k]) * np.sin(heading) + (y - fy[rows, k]) * np.cos(heading)
        return s, d
