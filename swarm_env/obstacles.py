"""Static obstacles for f_O (eq. 3) and the CBF obstacle constraints.

An obstacle is a plain object with one batched method,
``nearest_point(positions) -> points`` (same shape as ``positions``, ``(..., 2)``): the point of the
obstacle's boundary closest to each robot. Subclass :class:`Obstacle` (or duck-type it) to add your
own shapes. Solid shapes also define ``signed_distance(positions) -> (distance, outward_normal)``,
negative inside: :class:`Circle` does, so a robot that ends up inside a disc is pushed out by f_O,
its CBF row reports h < 0, and a start state inside it is refused. Shapes without it (walls,
duck-typed objects) are treated as thin: the distance to the nearest point, never negative.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Circle",
    "Obstacle",
    "Segment",
    "box_walls",
    "check_outside_obstacles",
    "closest_to_segment",
    "kernel_obstacles",
    "nearest_obstacle",
    "nearest_obstacle_points",
    "point_on_segment",
    "signed_distance",
]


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

    def signed_distance(self, positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(distance, outward unit normal) of each position; the distance is negative inside a solid shape.

        The default treats the obstacle as thin (a wall): the distance to :meth:`nearest_point`.
        """
        return _unsigned(self, positions)

    def patch(self):  # pragma: no cover - drawing helper, exercised by the render tests
        """A matplotlib artist drawing the obstacle, or None (not drawn). Override to draw your shape."""
        return None


def _unsigned(obstacle: object, positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distance to the nearest point and the unit normal pointing from it to the robot (+x if they coincide)."""
    diff = positions - obstacle.nearest_point(positions)  # type: ignore[attr-defined]
    dist = np.sqrt(np.einsum("...i,...i->...", diff, diff))
    normal = np.zeros_like(diff)
    normal[..., 0] = 1.0
    np.divide(diff, dist[..., None], out=normal, where=(dist > 0)[..., None])
    return dist, normal


def signed_distance(obstacle: object, positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:meth:`Obstacle.signed_distance` of any obstacle object (duck-typed ones are treated as thin)."""
    method = getattr(obstacle, "signed_distance", None)
    return method(positions) if method is not None else _unsigned(obstacle, positions)


def point_on_segment(a: NDArray[np.float64], b: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    """The point of each segment [a, b] nearest to p (all (..., 2))."""
    d = b - a
    dd = np.einsum("...i,...i->...", d, d)
    t = np.zeros(dd.shape)
    np.divide(np.einsum("...i,...i->...", p - a, d), dd, out=t, where=dd > 0)
    return a + np.clip(t, 0.0, 1.0)[..., None] * d


def closest_to_segment(obstacle: object, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The point of each segment [a, b] (arrays (..., 2)) closest to the obstacle.

    Exact for :class:`Circle` and :class:`Segment` (their ``closest_to_segment`` methods); for any other
    (convex) obstacle, a ternary search along the segment: the distance to a convex set is a convex
    function of the position, so its restriction to the segment has one minimum.
    """
    method = getattr(obstacle, "closest_to_segment", None)
    if method is not None:
        return method(a, b)
    lo, hi = np.zeros(a.shape[:-1]), np.ones(a.shape[:-1])
    d = b - a

    def dist(t: NDArray[np.float64]) -> NDArray[np.float64]:
        return signed_distance(obstacle, a + t[..., None] * d)[0]

    for _ in range(60):  # (2/3)^60 ~ 3e-11 of the segment
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        closer = dist(m1) <= dist(m2)
        hi = np.where(closer, m2, hi)
        lo = np.where(closer, lo, m1)
    return a + (0.5 * (lo + hi))[..., None] * d


class Circle(Obstacle):
    """A solid disc with ``center`` and ``radius`` (the nearest point lies on its rim)."""

    def __init__(self, center: ArrayLike, radius: float) -> None:
        self.center = _point(center, "center")
        if not np.isfinite(radius) or radius <= 0:
            raise ValueError(f"radius must be > 0, got {radius!r}")
        self.radius = float(radius)

    def _radial(self, positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        d = positions - self.center
        norm = np.sqrt(np.einsum("...i,...i->...", d, d))
        unit = np.zeros_like(d)
        unit[..., 0] = 1.0  # a robot exactly at the centre: pick +x, any rim point is nearest
        np.divide(d, norm[..., None], out=unit, where=(norm > 0)[..., None])
        return norm, unit

    def nearest_point(self, positions: NDArray[np.float64]) -> NDArray[np.float64]:
        """The nearest point of the rim (from inside as well as from outside)."""
        _, unit = self._radial(positions)
        return self.center + self.radius * unit

    def signed_distance(self, positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """||x - center|| - radius (negative inside the disc) and the outward radial unit normal."""
        norm, unit = self._radial(positions)
        return norm - self.radius, unit

    def closest_to_segment(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """The point of each segment [a, b] nearest to the disc (the one nearest to its centre)."""
        return point_on_segment(a, b, np.broadcast_to(self.center, a.shape))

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

    def closest_to_segment(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """The point of each segment [a, b] nearest to this wall (segment-segment closest points)."""
        # The minimum of the distance between two segments is attained at an endpoint of one of them
        # unless they cross; check the crossing, then the four endpoint-to-segment candidates.
        d = b - a
        e = self._dir
        denom = d[..., 0] * e[1] - d[..., 1] * e[0]
        w = self.start - a
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a subnormal denominator overflows: no crossing
            t = (w[..., 0] * e[1] - w[..., 1] * e[0]) / denom
            u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom
        # parallel (or collinear) segments have no single crossing: a relative test, not denom != 0
        scale = np.linalg.norm(d, axis=-1) * math.sqrt(self._len2)
        crossing = (np.abs(denom) > 1e-12 * scale) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
        ends = (np.broadcast_to(self.start, a.shape), np.broadcast_to(self.end, a.shape))
        cands = [a, b, point_on_segment(a, b, ends[0]), point_on_segment(a, b, ends[1])]
        best = cands[0]
        best_d = np.linalg.norm(cands[0] - self.nearest_point(cands[0]), axis=-1)
        for c in cands[1:]:
            dc = np.linalg.norm(c - self.nearest_point(c), axis=-1)
            closer = dc < best_d
            best = np.where(closer[..., None], c, best)
            best_d = np.where(closer, dc, best_d)
        cross_pt = a + np.where(crossing, t, 0.0)[..., None] * d
        return np.where(crossing[..., None], cross_pt, best)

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


def check_outside_obstacles(obstacles: Sequence[object], positions: NDArray[np.float64]) -> None:
    """Refuse (ValueError) start ``positions`` (batch, robots, 2) with a robot inside one of ``obstacles``."""
    for k, obs in enumerate(obstacles):
        d, _ = signed_distance(obs, positions)
        if np.any(d < 0):
            s, i = map(int, np.argwhere(d < 0)[0])
            raise ValueError(
                f"start state: robot {i} of swarm {s} at {positions[s, i].tolist()} is inside obstacle {k} ({obs!r}); "
                "move the layout or the obstacle"
            )


def kernel_obstacles(obstacles: Sequence[object]) -> tuple[NDArray[np.int64], NDArray[np.float64], bool] | None:
    """``(kinds, params, fma)`` of :mod:`swarm_env.kernels.obstacles` for ``obstacles``, or None where the
    kernels do not apply: numba missing, no obstacles, an obstacle that is not exactly a :class:`Circle`
    or :class:`Segment` (a subclass may override their geometry), or a BLAS product the kernels do not
    reproduce (:func:`~swarm_env.kernels.obstacles.matmul_mode`).

    Packed on every call, not cached: the parameters are read from the objects as they are now."""
    from swarm_env.kernels import jit

    if not jit.HAVE_NUMBA or not obstacles:
        return None
    from swarm_env.kernels import obstacles as kern

    rows: list[tuple[int, tuple[float, ...]]] = []
    for obs in obstacles:
        if type(obs) is Segment:
            start, end, e = obs.start, obs.end, obs._dir
            rows.append((kern.SEGMENT, (start[0], start[1], end[0], end[1], e[0], e[1], obs._len2, math.sqrt(obs._len2))))
        elif type(obs) is Circle:
            rows.append((kern.CIRCLE, (obs.center[0], obs.center[1], obs.radius)))
        else:
            return None
    fma = kern.matmul_mode()
    if fma is None:
        return None
    return (*kern.packed_params(rows), fma)


def _batched(positions: object) -> bool:
    """Whether ``positions`` is a float64 (batch, robots, 2) array, the kernels' layout."""
    if not isinstance(positions, np.ndarray):
        return False
    return positions.dtype == np.float64 and positions.ndim == 3 and positions.shape[-1] == 2


def nearest_obstacle(
    obstacles: Sequence[Obstacle], positions: NDArray[np.float64], *, numba: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Over all obstacles, the one with the least signed distance: ``(points, signed distances, outward normals)``.

    With no obstacles: zero points and normals, distances +inf. Circles and segments go through a
    numba kernel (the same bits as the numpy loop below, which ``numba=False`` runs).
    """
    if not obstacles:
        return np.zeros_like(positions), np.full(positions.shape[:-1], np.inf), np.zeros_like(positions)
    packed = kernel_obstacles(obstacles) if numba and _batched(positions) else None
    if packed is not None:
        from swarm_env.kernels import jit
        from swarm_env.kernels.obstacles import nearest_kernels

        pos = np.ascontiguousarray(positions, dtype=np.float64)
        points, normals = np.empty_like(pos), np.empty_like(pos)
        dist = np.empty(pos.shape[:-1])
        kinds, params, fma = packed
        jit.pick(nearest_kernels(), pos.shape[0] * pos.shape[1])(pos, kinds, params, fma, points, dist, normals)
        return points, dist, normals
    best_d, best_n = signed_distance(obstacles[0], positions)
    best_p = obstacles[0].nearest_point(positions)
    for obs in obstacles[1:]:
        d, n = signed_distance(obs, positions)
        p = obs.nearest_point(positions)
        closer = d < best_d
        best_p = np.where(closer[..., None], p, best_p)
        best_n = np.where(closer[..., None], n, best_n)
        best_d = np.where(closer, d, best_d)
    return best_p, best_d, best_n


def nearest_obstacle_points(
    obstacles: Sequence[Obstacle], positions: NDArray[np.float64], *, numba: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(points, signed distances)`` of :func:`nearest_obstacle` (distances +inf without obstacles)."""
    points, dist, _ = nearest_obstacle(obstacles, positions, numba=numba)
    return points, dist
