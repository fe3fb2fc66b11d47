"""Kernels of the obstacle geometry of :class:`~swarm_env.obstacles.Segment` and
:class:`~swarm_env.obstacles.Circle`: the nearest obstacle of every robot (f_O and the observation) and
the sampled-data obstacle rows of the CBF filter, one pass over robots and obstacles.

Each helper repeats, operation for operation, the numpy method it stands for (named in its
docstring), so that the kernels give the same bits as the numpy path. Three things of numpy's
arithmetic are reproduced on purpose:

* ``np.einsum("...i,...i->...", a, b)`` of two 2-vectors is ``a0 b0 + a1 b1`` added to its zeroed
  output: a zero result is +0 (:func:`_dot2` adds 0.0 for that).
* ``(positions - start) @ dir`` in :meth:`Segment.nearest_point` goes to BLAS (a matrix-vector
  product), whose kernel on CPUs with FMA computes ``fma(w0, e0, w1 e1)``, on others the plain sum.
  :func:`matmul_mode` finds out which by running numpy's product on probe values, and the kernels take
  the answer as an argument; if numpy's product matches neither, the callers keep the numpy path.
* ``np.clip`` lets NaN through and maps -0 to +0 (:func:`_clip01`); ``np.linalg.norm`` of a 2-vector
  is ``sqrt(x0 x0 + x1 x1)``.

numba compiles without fastmath, so no multiply-add is contracted unless written as :func:`_fma`.
Divisions by zero never happen (numba would raise): every division the numpy code guards with
``where=`` is guarded here by the same test, and the crossing test of two segments divides only when
its denominator passes the test that makes the quotient matter.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.kernels import jit
from swarm_env.kernels.cbf import ROUNDOFF_BAND
from swarm_env.kernels.qp import FEAS_TOL

__all__ = ["CIRCLE", "SEGMENT", "matmul_mode", "nearest_kernels", "sampled_row_kernels", "sampled_rows"]

#: Obstacle kinds in the ``kinds`` array the kernels take; ``params`` rows (float64, 8 entries):
#: a segment's start x, y, end x, y, direction x, y (``Segment._dir``), its ``_len2`` and sqrt(_len2);
#: a circle's centre x, y and radius (the rest unused).
SEGMENT, CIRCLE = 0, 1

prange = range  # numba.prange once compiled
_fma: Any = None  # the llvm.fma intrinsic once compiled


def _dot2(ax, ay, bx, by):  # pragma: no cover - compiled by numba
    """np.einsum("...i,...i->...") of two 2-vectors."""
    return (ax * bx + ay * by) + 0.0


def _clip01(t):  # pragma: no cover - compiled by numba
    """np.clip(t, 0.0, 1.0): NaN stays NaN, -0 becomes +0."""
    if not t != t:
        t = t if t > 0.0 else 0.0
    if not t != t:
        t = t if t < 1.0 else 1.0
    return t


def _seg_nearest(px, py, prm, fma):  # pragma: no cover - compiled by numba
    """Segment.nearest_point of (px, py): the BLAS product (fma or plain, see the module docstring)."""
    wx = px - prm[0]
    wy = py - prm[1]
    if fma:
        m = _fma(wx, prm[4], wy * prm[5]) + 0.0
    else:
        m = (wx * prm[4] + wy * prm[5]) + 0.0
    s = _clip01(m / prm[6])
    return prm[0] + s * prm[4], prm[1] + s * prm[5]


def _unit(dx, dy, norm):  # pragma: no cover - compiled by numba
    """d / ||d|| where ||d|| > 0, else +x (the ``where=`` divisions of Circle._radial and _unsigned)."""
    if norm > 0:
        return dx / norm, dy / norm
    return 1.0, 0.0


def _signed(kind, prm, px, py, fma):  # pragma: no cover - compiled by numba
    """(signed distance, outward normal x, y, nearest point x, y) of (px, py): Circle.signed_distance and
    Circle.nearest_point, or for a segment _unsigned and Segment.nearest_point."""
    if kind == 1:
        dx = px - prm[0]
        dy = py - prm[1]
        norm = math.sqrt(_dot2(dx, dy, dx, dy))
        ux, uy = _unit(dx, dy, norm)
        return norm - prm[2], ux, uy, prm[0] + prm[2] * ux, prm[1] + prm[2] * uy
    qx, qy = _seg_nearest(px, py, prm, fma)
    dx = px - qx
    dy = py - qy
    dist = math.sqrt(_dot2(dx, dy, dx, dy))
    nx, ny = _unit(dx, dy, dist)
    return dist, nx, ny, qx, qy


def _point_on_segment(ax, ay, bx, by, px, py):  # pragma: no cover - compiled by numba
    """point_on_segment: the point of [a, b] nearest to p."""
    dx = bx - ax
    dy = by - ay
    dd = _dot2(dx, dy, dx, dy)
    t = 0.0
    if dd > 0:
        t = _dot2(px - ax, py - ay, dx, dy) / dd
    t = _clip01(t)
    return ax + t * dx, ay + t * dy


def _gap(cx, cy, prm, fma):  # pragma: no cover - compiled by numba
    """np.linalg.norm(c - Segment.nearest_point(c))."""
    qx, qy = _seg_nearest(cx, cy, prm, fma)
    gx = cx - qx
    gy = cy - qy
    return math.sqrt(gx * gx + gy * gy)


def _closest(kind, prm, ax, ay, bx, by, fma):  # pragma: no cover - compiled by numba
    """Circle.closest_to_segment or Segment.closest_to_segment: the point of [a, b] nearest to the obstacle."""
    if kind == 1:
        return _point_on_segment(ax, ay, bx, by, prm[0], prm[1])
    dx = bx - ax
    dy = by - ay
    ex, ey = prm[4], prm[5]
    denom = dx * ey - dy * ex
    wx = prm[0] - ax
    wy = prm[1] - ay
    scale = math.sqrt(dx * dx + dy * dy) * prm[7]
    if abs(denom) > 1e-12 * scale:  # false for denom == 0: the quotients below then do not matter
        t = (wx * ey - wy * ex) / denom
        u = (wx * dy - wy * dx) / denom
        if t >= 0 and t <= 1 and u >= 0 and u <= 1:
            return ax + t * dx, ay + t * dy
    best_x, best_y = ax, ay
    best_d = _gap(ax, ay, prm, fma)
    for c in range(3):
        if c == 0:
            cx, cy = bx, by
        elif c == 1:
            cx, cy = _point_on_segment(ax, ay, bx, by, prm[0], prm[1])
        else:
            cx, cy = _point_on_segment(ax, ay, bx, by, prm[2], prm[3])
        dc = _gap(cx, cy, prm, fma)
        if dc < best_d:
            best_x, best_y, best_d = cx, cy, dc
    return best_x, best_y


def _nearest_loop(pos, kinds, params, fma, points, dist, normal):  # pragma: no cover - compiled by numba
    """nearest_obstacle: per robot the obstacle of least signed distance (the first one on ties):
    points (batch, robots, 2), dist (batch, robots), normal (batch, robots, 2)."""
    B, N, K = pos.shape[0], pos.shape[1], kinds.shape[0]
    for b in prange(B):
        for i in range(N):
            px, py = pos[b, i, 0], pos[b, i, 1]
            bd, bnx, bny, bqx, bqy = _signed(kinds[0], params[0], px, py, fma)
            for k in range(1, K):
                d, nx, ny, qx, qy = _signed(kinds[k], params[k], px, py, fma)
                if d < bd:
                    bd, bnx, bny, bqx, bqy = d, nx, ny, qx, qy
            points[b, i, 0] = bqx
            points[b, i, 1] = bqy
            dist[b, i] = bd
            normal[b, i, 0] = bnx
            normal[b, i, 1] = bny


def _sampled_rows_loop(  # pragma: no cover - compiled by numba
    pos, vel, relax, kinds, params, fma, coef, box, A, rhs_out, h_out, ok
):
    """sampled_obstacle_rows: per robot and obstacle the row's normal A (batch, robots, obstacles, 2),
    right-hand side, h and whether it can bind in the box. ``coef`` = (r_o, c_v, c_u, m / eta, T_c / eta,
    u_max); ``relax`` (batch,) = 1 - min(gamma T_c, 1); without ``box`` reach and full force are inf."""
    r_o, c_v, c_u, tau, k_z, umax = coef[0], coef[1], coef[2], coef[3], coef[4], coef[5]
    B, N, K = pos.shape[0], pos.shape[1], kinds.shape[0]
    for b in prange(B):
        lam = relax[b]
        for i in range(N):
            px, py = pos[b, i, 0], pos[b, i, 1]
            vx, vy = vel[b, i, 0], vel[b, i, 1]
            zx = px + tau * vx
            zy = py + tau * vy
            x0x = px + c_v * vx
            x0y = py + c_v * vy
            for k in range(K):
                kind, prm = kinds[k], params[k]
                sx, sy = _closest(kind, prm, px, py, zx, zy, fma)
                d, nx, ny, _, _ = _signed(kind, prm, sx, sy, fma)
                h = d - r_o
                R = r_o + lam * (d - r_o)
                if not (R < d or R != R):  # np.minimum(R, d)
                    R = d
                ex = _dot2(nx, ny, x0x - sx, x0y - sy)
                ex = ex if ex > 0.0 or ex != ex else 0.0
                ez = _dot2(nx, ny, zx - sx, zy - sy)
                ez = ez if ez > 0.0 or ez != ez else 0.0
                keep = d - R
                if h < -ROUNDOFF_BAND:  # outside the safe set: the obstacle's halfplane at the robot
                    d0, nx, ny, _, _ = _signed(kind, prm, px, py, fma)
                    ex = _dot2(nx, ny, x0x - px, x0y - py) + d0
                    ez = _dot2(nx, ny, zx - px, zy - py) + d0
                    keep = -r_o
                ax, ay = -nx, -ny
                rx = (ex + keep) / c_u
                rz = (ez + keep) / k_z
                rhs = rx if rx < rz or rx != rx else rz  # np.minimum
                rhs = rhs - FEAS_TOL * (1.0 + abs(rhs))
                reach = math.inf
                if box:
                    reach = umax * (abs(ax) + abs(ay))
                if not h >= -ROUNDOFF_BAND:
                    full = math.inf
                    if box:
                        big = max(abs(ax), abs(ay))
                        full = umax / big if big != 0 else math.inf
                    m = -full
                    rhs = rhs if rhs > m or rhs != rhs else m  # np.maximum
                A[b, i, k, 0] = ax
                A[b, i, k, 1] = ay
                rhs_out[b, i, k] = rhs
                h_out[b, i, k] = h
                ok[b, i, k] = rhs < reach


def _matmul_loop(w, e, fma, out):  # pragma: no cover - compiled by numba
    """The product of :func:`_seg_nearest` for (n, 2) rows ``w`` and a 2-vector ``e``."""
    for r in range(w.shape[0]):
        if fma:
            out[r] = _fma(w[r, 0], e[0], w[r, 1] * e[1]) + 0.0
        else:
            out[r] = (w[r, 0] * e[0] + w[r, 1] * e[1]) + 0.0


def _make_fma() -> Any:
    """The llvm.fma.f64 intrinsic: a * b + c rounded once (exact in software where the CPU has no FMA)."""
    from numba.core import types
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, a, b, c):  # pragma: no cover - runs inside numba's typing
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return sig, codegen

    return fma


@functools.cache
def _bind() -> None:
    """Compile the helpers (inlined) and bind them, with prange and the intrinsic, into the globals."""
    g = globals()
    jit.bind_prange(g)
    g["_fma"] = _make_fma()
    for name in ("_dot2", "_clip01", "_seg_nearest", "_unit", "_signed", "_point_on_segment", "_gap", "_closest"):
        g[name] = jit.inline(g[name])


@functools.cache
def nearest_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the nearest obstacle of every robot."""
    _bind()
    return jit.jit_variants(_nearest_loop)


@functools.cache
def sampled_row_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the sampled-data obstacle rows."""
    _bind()
    return jit.jit_variants(_sampled_rows_loop)


@functools.cache
def matmul_mode() -> bool | None:
    """How numpy computes ``w @ e`` for (..., 2) rows and a 2-vector here: True as ``fma(w0, e0, w1 e1)``,
    False as the plain sum, None if neither (the callers then keep the numpy path).

    Probed on values where the two differ (about one row in ten), in the layout of
    :meth:`Segment.nearest_point` (a fresh (batch, robots, 2) array times the segment's direction).
    """
    if not jit.HAVE_NUMBA:
        return None
    _bind()
    kernel = jit.load_numba().njit(cache=True)(_matmul_loop)
    rng = np.random.default_rng(12345)
    w = rng.normal(size=(16, 20, 2)) * rng.choice([1e-3, 1.0, 1e3], size=(16, 20, 2))
    e = rng.normal(size=2)
    got = w @ e
    flat = np.ascontiguousarray(w.reshape(-1, 2))
    for fma in (True, False):
        out = np.empty(flat.shape[0])
        kernel(flat, e, fma, out)
        if np.array_equal(out.reshape(got.shape).view(np.int64), got.view(np.int64)):
            return fma
    return None


def packed_params(rows: list[tuple[int, tuple[float, ...]]]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The ``kinds`` and ``params`` arrays of (kind, parameters) pairs (see :data:`SEGMENT`)."""
    kinds = np.array([k for k, _ in rows], dtype=np.int64)
    params = np.zeros((len(rows), 8))
    for r, (_, p) in enumerate(rows):
        params[r, : len(p)] = p
    return kinds, params


def sampled_rows(
    positions: Any, velocities: Any, relax: Any, packed: tuple, coef: tuple, box: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """:func:`swarm_env.cbf.constraints.sampled_obstacle_rows` by the kernel: (A, b, h, ok) per robot and
    obstacle (``packed``: :func:`~swarm_env.obstacles.kernel_obstacles`)."""
    kinds, params, fma = packed
    bsz, n, _ = positions.shape
    k = kinds.shape[0]
    A = np.empty((bsz, n, k, 2))
    b, h = np.empty((bsz, n, k)), np.empty((bsz, n, k))
    ok = np.empty((bsz, n, k), dtype=np.bool_)
    c = np.ascontiguousarray
    pos, vel = c(positions, dtype=np.float64), c(velocities, dtype=np.float64)
    kernel = jit.pick(sampled_row_kernels(), bsz * n)
    kernel(pos, vel, c(relax, dtype=np.float64), kinds, params, fma, np.array(coef, dtype=np.float64), box, A, b, h, ok)
    return A, b, h, ok
