r"""The decentralized CBF constraints of section 3.2, built for every robot of every swarm at once.

Derivation (robot i, neighbour j). Let q1 = x_ij = x_j - x_i, q2 = v_j - v_i, r = ||q1||,
n = q1 / r and s = q2 . n. The safety function (9) is

    h(q) = r + s T_c - r_s.

Its gradient: dh/dq1 = n + (T_c / r) (q2 - s n) (the derivative of q2 . q1 / ||q1||), and
dh/dq2 = T_c n. The relative dynamics (10) are q1' = q2, q2' = -(eta/m) q2 + (u_j - u_i) / m, so

    L_f h = dh/dq1 . q2 + dh/dq2 . (-(eta/m) q2) = s + (T_c / r) (||q2||^2 - s^2) - (eta/m) T_c s,
    L_g h = dh/dq2 . (1/m) = (T_c / m) n^T.

Robot i's share (12) of constraint (11), L_f h - 2 L_g h u_i + gamma h >= 0, is the halfplane

    (2 T_c / m) n . u_i <= L_f h + gamma h.

Obstacles (beyond the paper), one row per obstacle within sensing range. With r the robot's
signed distance to the obstacle (negative inside a solid one), n = -n_out the unit normal towards
it and s = dr/dt = n_out . v_i (static obstacle), q2' = -(eta/m) q2 - u_i / m and the whole term
belongs to robot i (no factor 2): (T_c / m) n . u_i <= L_f h + gamma h, with h = r + s T_c - r_o. The curvature term
(T_c / r)(||q2||^2 - s^2) is dropped for obstacles: it is exact for a point and zero for a flat
wall, and dropping it is the conservative choice for every convex obstacle.

Every row is divided by the norm of its left-hand side (2 T_c / m, resp. T_c / m), so all rows are
unit normals with right-hand sides in newtons. This leaves the halfplanes unchanged but makes the QP
well scaled (the raw rows have norm 0.04 against right-hand sides of O(1-10), which is what makes
Clarabel stall on some states). The actuator box |u_x|, |u_y| <= u_max adds four rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.core import PairGeometry, pair_geometry

__all__ = ["CBFRows", "cbf_rows", "obstacle_rows"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CBFRows:
    """Halfplanes A u <= b of every robot's QP (15), padded to a common row count M.

    Attributes:
        A: unit row normals (batch, robots, M, 2). b: right-hand sides (batch, robots, M).
        valid: which rows exist (padding rows are invalid: A = 0, b = 1).
        soft: rows that the infeasibility relaxation may violate (the CBF rows); the actuator
            box rows are hard.
        h: the safety function of each CBF row (inf elsewhere), (batch, robots, M).
        n_pairs: how many of the M rows are robot-robot rows (the first ones).
    """

    A: Array
    b: Array
    valid: NDArray[np.bool_]
    soft: NDArray[np.bool_]
    h: Array
    n_pairs: int


def obstacle_rows(
    config: SwarmConfig, positions: Array, velocities: Array, gamma: Array, obstacle_distance: float
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """One row per obstacle within sensing range max(d_o, r_v), from its signed distance.

    With r the signed distance to the obstacle (negative inside a solid one) and n_out its outward
    normal, r' = n_out . v, so s = n_out . v and h = r + s T_c - r_o; the row constrains the
    push towards the obstacle, (T_c / m) (-n_out) . u <= L_f h + gamma h. Inside a solid obstacle
    h < 0 and the row demands a push out. One row per obstacle (not only the nearest one) so that a
    robot in a corner, where two walls are equally near, is constrained by both.
    Returns A (batch, robots, n_obstacles, 2), b, h, valid.
    """
    from swarm_env.obstacles import signed_distance

    a = config.eta / config.m
    T_c, m = config.T_c, config.m
    rng = max(config.d_o, config.r_v)
    A_list, b_list, h_list, ok_list = [], [], [], []
    for obs in config.obstacles:
        dist, n_out = signed_distance(obs, positions)
        seen = dist <= rng
        s = (velocities * n_out).sum(-1)
        h = dist + s * T_c - obstacle_distance
        rhs = (m / T_c) * (s - a * T_c * s + gamma[:, None] * h)
        A_list.append(np.where(seen[..., None], -n_out, 0.0))
        b_list.append(np.where(seen, rhs, 1.0))
        h_list.append(h)
        ok_list.append(seen)
    return np.stack(A_list, axis=2), np.stack(b_list, axis=2), np.stack(h_list, axis=2), np.stack(ok_list, axis=2)


def cbf_rows(
    config: SwarmConfig,
    positions: Array,
    velocities: Array,
    gamma: Array,
    *,
    obstacle_distance: float,
    include_box: bool = True,
    geometry: PairGeometry | None = None,
) -> CBFRows:
    """Build the constraints of QP (15) for all robots. ``gamma`` has shape (batch,).

    ``geometry``: the pair geometry of ``positions`` if the caller already has it (the core caches it).
    """
    bsz, n, _ = positions.shape
    T_c, m, a = config.T_c, config.m, config.eta / config.m
    geom = pair_geometry(positions, config.r_v) if geometry is None else geometry
    nb = geom.neighbours
    k = int(nb.sum(axis=-1).max()) if n > 1 else 0
    g = gamma[:, None, None]

    rows_A, rows_b, rows_h, rows_valid = [], [], [], []
    if k > 0:
        key = np.where(nb, geom.dist, np.inf)
        order = np.argsort(key, axis=-1, kind="stable")[..., :k]  # the neighbours, nearest first
        valid = np.take_along_axis(nb, order, axis=-1)
        r = np.take_along_axis(geom.dist, order, axis=-1)
        r = np.where(valid, r, 1.0)
        r = np.maximum(r, 1e-12)
        nx = np.take_along_axis(geom.dx, order, axis=-1) / r
        ny = np.take_along_axis(geom.dy, order, axis=-1) / r
        vx, vy = velocities[..., 0], velocities[..., 1]
        qx = np.take_along_axis(np.broadcast_to(vx[:, None, :], (bsz, n, n)), order, axis=-1) - vx[..., None]
        qy = np.take_along_axis(np.broadcast_to(vy[:, None, :], (bsz, n, n)), order, axis=-1) - vy[..., None]
        s = qx * nx + qy * ny
        h = r + s * T_c - config.r_s
        lfh = s + (T_c / r) * (qx * qx + qy * qy - s * s) - a * T_c * s
        rhs = (m / (2.0 * T_c)) * (lfh + g * h)
        rows_A.append(np.stack([nx, ny], axis=-1))
        rows_b.append(rhs)
        rows_h.append(np.where(valid, h, np.inf))
        rows_valid.append(valid)

    if config.obstacles:
        A_o, b_o, h_o, ok_o = obstacle_rows(config, positions, velocities, gamma, obstacle_distance)
        rows_A.append(A_o)
        rows_b.append(b_o)
        rows_h.append(np.where(ok_o, h_o, np.inf))
        rows_valid.append(ok_o)

    n_soft = sum(x.shape[-1] for x in rows_b)
    if include_box and config.u_max is not None:
        box = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        rows_A.append(np.broadcast_to(box, (bsz, n, 4, 2)))
        rows_b.append(np.full((bsz, n, 4), float(config.u_max)))
        rows_h.append(np.full((bsz, n, 4), np.inf))
        rows_valid.append(np.ones((bsz, n, 4), dtype=bool))

    if not rows_A:
        empty = np.zeros((bsz, n, 0))
        return CBFRows(np.zeros((bsz, n, 0, 2)), empty, empty.astype(bool), empty.astype(bool), empty, 0)
    A = np.concatenate(rows_A, axis=2)
    b = np.concatenate(rows_b, axis=2)
    valid = np.concatenate(rows_valid, axis=2)
    A = np.where(valid[..., None], A, 0.0)
    b = np.where(valid, b, 1.0)
    soft = np.zeros(valid.shape, dtype=bool)
    soft[..., :n_soft] = True
    soft &= valid
    return CBFRows(A=A, b=b, valid=valid, soft=soft, h=np.concatenate(rows_h, axis=2), n_pairs=k)
