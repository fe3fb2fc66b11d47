"""The scalar solver of the 2-variable QPs  min 1/2 ||u - u_hat||^2  s.t.  A u <= b, one robot at a time.

The optimum is the Euclidean projection of u_hat onto a convex polygon: u_hat itself, its projection
onto one constraint line, or the vertex of two lines. :func:`_solve_one` enumerates those candidates
(active-set enumeration, exact); :func:`_solve_one_dual` reaches the same optimum by a dual active-set
method in O(rows) per iteration (the sampled condition's QPs have many rows). An infeasible QP is
solved through the relaxation of :mod:`swarm_env.cbf.qp` (:func:`_relaxed_solve`, a damped
semismooth Newton method over the actuator box). :func:`_solve_all_loop` solves a batch, one robot
per iteration; the fused CBF kernels call the scalar routines directly.

The functions are plain Python until :func:`compiled` replaces them, in this module's globals, by
their numba builds (they call each other through those globals, which is how numba resolves them);
they stay callable from Python either way.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from swarm_env.kernels import jit

__all__ = ["ACTIVE_TOL", "FEAS_TOL", "compiled"]

#: A row a . u <= b counts as satisfied up to FEAS_TOL (1 + |b|), as active within ACTIVE_TOL (1 + |b|).
FEAS_TOL = 1e-9
ACTIVE_TOL = 1e-7

prange = range  # numba.prange once compiled (numba reads module globals at compile time)


# --------------------------------------------------------------------------- relaxation (scalar code)
def _relaxed_objective(u0, u1, A, b, soft, uh0, uh1, rho):
    f = 0.5 * ((u0 - uh0) ** 2 + (u1 - uh1) ** 2)
    for k in range(A.shape[0]):
        if soft[k]:
            r = A[k, 0] * u0 + A[k, 1] * u1 - b[k]
            if r > 0.0:
                f += 0.5 * rho * r * r
    return f


def _box_quadratic_min(h00, h01, h11, g0, g1, umax):
    """argmin 1/2 u^T H u - g^T u over the box |u_i| <= umax (umax may be inf): exact enumeration."""
    det = h00 * h11 - h01 * h01
    x0 = (h11 * g0 - h01 * g1) / det
    x1 = (h00 * g1 - h01 * g0) / det
    if abs(x0) <= umax and abs(x1) <= umax:
        return x0, x1
    best = math.inf
    b0 = 0.0
    b1 = 0.0
    for side in range(4):
        sgn = 1.0 if side % 2 == 0 else -1.0
        if side < 2:  # u0 fixed on an edge, minimise over u1
            c0 = sgn * umax
            c1 = min(max((g1 - h01 * c0) / h11, -umax), umax)
        else:
            c1 = sgn * umax
            c0 = min(max((g0 - h01 * c1) / h00, -umax), umax)
        q = 0.5 * (h00 * c0 * c0 + 2.0 * h01 * c0 * c1 + h11 * c1 * c1) - g0 * c0 - g1 * c1
        if q < best:
            best = q
            b0 = c0
            b1 = c1
    return b0, b1


def _relaxed_solve(A, b, soft, uh0, uh1, umax, rho):
    """Damped semismooth Newton for the relaxation (see module docstring). Returns (u0, u1)."""
    u0 = min(max(uh0, -umax), umax)
    u1 = min(max(uh1, -umax), umax)
    for _ in range(200):
        h00 = 1.0
        h01 = 0.0
        h11 = 1.0
        g0 = uh0
        g1 = uh1
        for k in range(A.shape[0]):
            if soft[k]:
                a0 = A[k, 0]
                a1 = A[k, 1]
                if a0 * u0 + a1 * u1 - b[k] > 0.0:
                    h00 += rho * a0 * a0
                    h01 += rho * a0 * a1
                    h11 += rho * a1 * a1
                    g0 += rho * a0 * b[k]
                    g1 += rho * a1 * b[k]
        n0, n1 = _box_quadratic_min(h00, h01, h11, g0, g1, umax)
        d0 = n0 - u0
        d1 = n1 - u1
        if d0 * d0 + d1 * d1 <= 1e-24 * (1.0 + u0 * u0 + u1 * u1):
            break
        f0 = _relaxed_objective(u0, u1, A, b, soft, uh0, uh1, rho)
        t = 1.0
        for _ls in range(60):
            if _relaxed_objective(u0 + t * d0, u1 + t * d1, A, b, soft, uh0, uh1, rho) <= f0:
                break
            t *= 0.5
        u0 += t * d0
        u1 += t * d1
    return u0, u1


# --------------------------------------------------------------------------- enumeration and dual active set
def _count_active(A, b, valid, u0, u1):
    c = 0
    for k in range(A.shape[0]):
        if valid[k] and A[k, 0] * u0 + A[k, 1] * u1 >= b[k] - ACTIVE_TOL * (1.0 + abs(b[k])):
            c += 1
    return c


def _feasible(A, b, valid, u0, u1):
    for k in range(A.shape[0]):
        if valid[k] and A[k, 0] * u0 + A[k, 1] * u1 > b[k] + FEAS_TOL * (1.0 + abs(b[k])):
            return False
    return True


def _enumerate(A, b, n, uh0, uh1, thr):
    """The active-set enumeration over the first ``n`` rows of A u <= b, every one of them valid.

    Candidates, in this order: the projections of u_hat onto the lines it violates, then the vertices
    of two lines of which it violates at least one; the answer is the feasible candidate of least cost,
    the first one in that order on a tie. ``thr`` is scratch of length >= n for the rows' feasibility
    thresholds b + FEAS_TOL (1 + |b|) (the numbers :func:`_feasible` compares with, computed once per
    robot instead of once per candidate). Returns (u0, u1, found).
    """
    for k in range(n):
        thr[k] = b[k] + FEAS_TOL * (1.0 + abs(b[k]))
    best = math.inf
    b0 = 0.0
    b1 = 0.0
    for k in range(n):  # projections onto the violated lines
        vk = A[k, 0] * uh0 + A[k, 1] * uh1 - b[k]  # the violation of row k at u_hat
        if vk <= 0.0:
            continue
        c0 = uh0 - vk * A[k, 0]  # rows are unit normals
        c1 = uh1 - vk * A[k, 1]
        cost = (c0 - uh0) ** 2 + (c1 - uh1) ** 2
        if cost < best and _below(A, thr, n, c0, c1):
            best = cost
            b0 = c0
            b1 = c1
    for k in range(n):  # vertices: at least one of the two lines is violated by u_hat
        vk = A[k, 0] * uh0 + A[k, 1] * uh1 - b[k]
        for j in range(k + 1, n):
            if vk <= 0.0 and A[j, 0] * uh0 + A[j, 1] * uh1 - b[j] <= 0.0:
                continue
            det = A[k, 0] * A[j, 1] - A[k, 1] * A[j, 0]
            if abs(det) < 1e-12:
                continue
            c0 = (b[k] * A[j, 1] - A[k, 1] * b[j]) / det
            c1 = (A[k, 0] * b[j] - b[k] * A[j, 0]) / det
            cost = (c0 - uh0) ** 2 + (c1 - uh1) ** 2
            if cost < best and _below(A, thr, n, c0, c1):
                best = cost
                b0 = c0
                b1 = c1
    return b0, b1, best < math.inf


def _below(A, thr, n, u0, u1):
    """Does u satisfy the first n rows up to the feasibility tolerance (thresholds from :func:`_enumerate`)?"""
    for k in range(n):
        if A[k, 0] * u0 + A[k, 1] * u1 > thr[k]:
            return False
    return True


def _solve_one(A, b, valid, soft, uh0, uh1, umax, rho):
    """Exact solve of one robot's QP; returns (u0, u1, status)."""
    if _feasible(A, b, valid, uh0, uh1):
        return uh0, uh1, 0
    m = A.shape[0]
    n = 0
    for k in range(m):
        if valid[k]:
            n += 1
    # the valid rows, in order: the enumeration skips the others, so its candidates and their order are the same
    rows = np.empty((n, 2))
    rhs = np.empty(n)
    thr = np.empty(n)
    n = 0
    for k in range(m):
        if valid[k]:
            rows[n, 0] = A[k, 0]
            rows[n, 1] = A[k, 1]
            rhs[n] = b[k]
            n += 1
    u0, u1, found = _enumerate(rows, rhs, n, uh0, uh1, thr)
    if found:
        return u0, u1, 1
    return _backup(A, b, valid, soft, uh0, uh1, umax, rho)


def _solve_violated(A, b, valid, soft, n, uh0, uh1, umax, rho, thr):
    """:func:`_solve_one` past its check of u_hat (which violates a row), for a QP whose first n rows
    are all valid: the enumeration, then the backup. ``thr``: scratch, see :func:`_enumerate`."""
    u0, u1, found = _enumerate(A, b, n, uh0, uh1, thr)
    if found:
        return u0, u1, 1
    return _backup(A[:n], b[:n], valid[:n], soft[:n], uh0, uh1, umax, rho)


def _backup(A, b, valid, soft, uh0, uh1, umax, rho):
    """No candidate is feasible: u = 0 if it is (a degenerate cone through u = 0, rows with b ~ 0), else
    the relaxation (an infeasible QP). Returns (u0, u1, status)."""
    if _feasible(A, b, valid, 0.0, 0.0):
        return 0.0, 0.0, 1
    r0, r1 = _relaxed_solve(A, b, soft, uh0, uh1, umax, rho)
    return r0, r1, 2


def _candidate_ok(A, b, c0, c1, k1, k2, p):
    """Is (c0, c1) feasible for the rows k1, k2, p (indices < 0 are absent)?"""
    for k in (k1, k2, p):
        if k >= 0 and A[k, 0] * c0 + A[k, 1] * c1 > b[k] + FEAS_TOL * (1.0 + abs(b[k])):
            return False
    return True


def _solve_one_dual(A, b, valid, soft, uh0, uh1, umax, rho):
    """Exact solve of one robot's QP by a dual active-set method (Goldfarb-Idnani style, in 2-D).

    Start at u_hat; while some row is violated, add the most violated one, p, and move to the optimum
    over the active rows and p: the least-cost point, of the projection onto p and the vertices of p
    with each active row, that satisfies them all. That optimum's cost grows strictly, so no active
    set repeats and the loop ends, at a point feasible for every row and optimal for a relaxation of
    the QP: the optimum. Each iteration is O(rows), where :func:`_solve_one`'s enumeration is
    O(rows^3); with many rows (the sampled condition under full-box inputs) this is much faster.
    Anything unexpected (parallel rows, an iteration cap, an infeasible sub-problem) falls back to
    the enumeration, which also handles infeasible QPs (u = 0 backup, relaxation).
    """
    m = A.shape[0]
    x0 = uh0
    x1 = uh1
    k1 = -1
    k2 = -1
    for _it in range(2 * m + 4):
        p = -1
        worst = 0.0
        for k in range(m):
            if valid[k]:
                v = A[k, 0] * x0 + A[k, 1] * x1 - b[k]
                if v > FEAS_TOL * (1.0 + abs(b[k])) and v > worst:
                    worst = v
                    p = k
        if p < 0:
            return x0, x1, (0 if k1 < 0 else 1)
        best = math.inf
        n0 = 0.0
        n1 = 0.0
        a1 = -1
        a2 = -1
        vp = A[p, 0] * uh0 + A[p, 1] * uh1 - b[p]
        if vp > 0.0:  # the projection onto p alone (rows are unit normals)
            c0 = uh0 - vp * A[p, 0]
            c1 = uh1 - vp * A[p, 1]
            if _candidate_ok(A, b, c0, c1, k1, k2, -1):
                best = (c0 - uh0) ** 2 + (c1 - uh1) ** 2
                n0, n1, a1, a2 = c0, c1, p, -1
        for k in (k1, k2):  # the vertex of p with an active row
            if k < 0:
                continue
            det = A[k, 0] * A[p, 1] - A[k, 1] * A[p, 0]
            if abs(det) < 1e-12:
                continue
            c0 = (b[k] * A[p, 1] - A[k, 1] * b[p]) / det
            c1 = (A[k, 0] * b[p] - b[k] * A[p, 0]) / det
            cost = (c0 - uh0) ** 2 + (c1 - uh1) ** 2
            if cost < best and _candidate_ok(A, b, c0, c1, k1, k2, -1):
                best = cost
                n0, n1, a1, a2 = c0, c1, p, k
        if best == math.inf:
            break  # parallel rows or an infeasible sub-problem: let the enumeration decide
        x0, x1, k1, k2 = n0, n1, a1, a2
    return _solve_one(A, b, valid, soft, uh0, uh1, umax, rho)


def _solve_all_loop(A, b, valid, soft, u_hat, umax, rho, out, status, n_active):  # pragma: no cover - numba
    for r in prange(A.shape[0]):
        u0, u1, st = _solve_one(A[r], b[r], valid[r], soft[r], u_hat[r, 0], u_hat[r, 1], umax, rho)
        out[r, 0] = u0
        out[r, 1] = u1
        status[r] = st
        n_active[r] = _count_active(A[r], b[r], valid[r], u0, u1)


#: The small scalar routines are inlined into their callers (see :func:`swarm_env.kernels.jit.inline`).
_INLINE = ("_count_active", "_feasible", "_below", "_solve_violated")

_SCALAR = (
    "_relaxed_objective",
    "_box_quadratic_min",
    "_relaxed_solve",
    "_count_active",
    "_feasible",
    "_below",
    "_enumerate",
    "_solve_violated",
    "_backup",
    "_solve_one",
    "_candidate_ok",
    "_solve_one_dual",
)


@functools.cache
def compiled() -> dict[str, Any]:
    """Compile the scalar solver with numba on first use; returns the dispatchers the fused kernels
    and the batch solver use, with the (parallel, serial) batch kernels."""
    numba = jit.bind_prange(globals())
    g = globals()
    for name in _SCALAR:
        inline = "always" if name in _INLINE else "never"
        g[name] = numba.njit(cache=True, fastmath=False, inline=inline)(g[name])
    parallel, serial = jit.jit_variants(_solve_all_loop)
    return {
        "solve_one": g["_solve_one"],
        "solve_violated": g["_solve_violated"],
        "solve_one_dual": g["_solve_one_dual"],
        "count_active": g["_count_active"],
        "parallel": parallel,
        "serial": serial,
    }
