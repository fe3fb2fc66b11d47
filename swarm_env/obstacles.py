"""Static obstacles for f_O (eq. 3) and the CBF obstacle constraints.

An obstacle is a plain object with one batched method,
``nearest_point(positions) -> points`` (same shape as ``positions``, ``(..., 2)``): the point of the
obstacle closest to each robot. Subclass :class:`Obstacle` (or duck-type it) to add your own shapes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Circle", "Obstacle", "Segment", "box_walls", "nearest_obstacle_points"]


def _point(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite 2-D point, got {value!r}")
    return arr


class Obstacle(ABC):
    """Base class: a static obstacle described by its nearest point to any query position."""

    @abstractmethod
    def nearest_point(self, positions: NDArray[np.float64]) -> NDArray[np.float64]:
        """The obstacle point closest to each position, same shape as ``positions``."""

    def patch(self):  # pragma: no cover - drawing helper, exercised by the render tests
        """A matplotlib artist drawing the obstacle, or None (not drawn). Override to draw your shape."""
        return None


class Circle(Obstacle):
    """A solid disc with ``center`` and ``radius`` (the nearest point lies on its rim)."""

    def __init__(self, center: ArrayLike, radius: float) -> None:
        self.center = _point(center, "center")
        if not np.isfinite(radius) or radius <= 0:
            raise ValueError(f"radius must be > 0, got {radius!r}")
        self.radius = float(radius)

    def nearest_point(self, positions: NDArray[np.float64]) -> NDArray[np.float64]:
        d = positions - self.center
        norm = np.sqrt(np.einsum("...i,...i->...", d, d))
        unit = np.zeros_like(d)
        unit[..., 0] = 1.0  # a robot exactly at the centre: pick +x, any rim point is nearest
        np.divide(d, norm[..., None], out=unit, where=(norm > 0)[..., None])
        return self.center + self.radius * unit

    def patch(self):  # pragma: no cover
        from matplotlib.patches import Circle as MplCircle

        return MplCircle(tuple(self.center), self.radius, color="0.35", zorder=1)

    def __repr__(self) -> str:
        return f"Circle(center={self.center.tolist()}, radius={self.radius})"


class Segment(Obstacle):
    """A wall: the line segment from ``start`` to ``end``."""

    def __init__(self, start: ArrayLike, end: ArrayLike) -> None:
        self.start = _point(start, "start")
        self.end = _point(end, "end")
        self._dir = self.end - self.start
        self._len2 = float(self._dir @ self._dir)
        if self._len2 == 0:
            raise ValueError("start and end of a Segment must differ")

    def nearest_point(self, positions: NDArray[np.float64]) -> NDArray[np.float64]:
        s = np.clip(((positions - self.start) @ self._dir) / self._len2, 0.0, 1.0)
        return self.start + s[..., None] * self._dir

    def patch(self):  # pragma: no cover
        from matplotlib.lines import Line2D

        xs, ys = zip(self.start, self.end)
        return Line2D(xs, ys, color="0.35", linewidth=3, zorder=1)

    def __repr__(self) -> str:
        return f"Segment(start={self.start.tolist()}, end={self.end.tolist()})"


def box_walls(xmin: float, xmax: float, ymin: float, ymax: float) -> tuple[Segment, ...]:
    """Four segments enclosing the rectangle [xmin, xmax] x [ymin, ymax]."""
    if not (xmin < xmax and ymin < ymax):
        raise ValueError(f"box_walls needs xmin < xmax and ymin < ymax, got {(xmin, xmax, ymin, ymax)}")
    corners = [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]
    return tuple(Segment(corners[k], corners[(k + 1) % 4]) for k in range(4))


def nearest_obstacle_points(
    obstacles: Sequence[Obstacle], positions: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Nearest point over all obstacles and its distance, for positions of shape (..., 2).

    Returns ``(points, distances)``; with no obstacles, points are NaN-free zeros and distances +inf.
    """
    if not obstacles:
        return np.zeros_like(positions), np.full(positions.shape[:-1], np.inf)
    best_p = obstacles[0].nearest_point(positions)
    diff = best_p - positions
    best_d = np.sqrt(np.einsum("...i,...i->...", diff, diff))
    for obs in obstacles[1:]:
        p = obs.nearest_point(positions)
        diff = p - positions
        d = np.sqrt(np.einsum("...i,...i->...", diff, diff))
        closer = d < best_d
        best_p = np.where(closer[..., None], p, best_p)
        best_d = np.where(closer, d, best_d)
    return best_p, best_d
