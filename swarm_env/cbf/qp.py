"""Exact solvers for the 2-variable QPs  min 1/2 ||u - u_hat||^2  s.t.  A u <= b.

The optimum is the Euclidean projection of u_hat onto a convex polygon, so it is one of: u_hat
itself, the projection of u_hat onto one constraint line, or the vertex where two constraint lines
cross. Enumerating those candidates and keeping the feasible one of least cost is exact (active-set
enumeration). Two implementations give the same answers:

* the numba kernel of :mod:`swarm_env.kernels.qp` (one loop per robot, parallel over robots, no
  temporaries) used when numba is installed (the ``fast`` extra), and
* a vectorized numpy version (all candidates of all robots as arrays, below), used otherwise.

They are written by hand because no maintained library solves millions of tiny QPs per second:
general QP solvers (Clarabel, OSQP, DAQP) pay a per-problem overhead far above the solve itself
here (``benchmarks/bench_peers.py`` compares them).

Infeasible QPs (possible when robots are dense, as the paper warns) are solved through the
relaxation

    min 1/2 ||u - u_hat||^2 + rho/2 sum_{soft k} max(0, a_k . u - b_k)^2   s.t. the hard (box) rows,

a strongly convex piecewise-quadratic problem, by a damped semismooth Newton method whose steps
minimise the active quadratic exactly over the actuator box. The cvxpy backend solves the same
relaxation with explicit slack variables.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from swarm_env.kernels import jit
from swarm_env.kernels import qp as _kernels
from swarm_env.kernels.jit import HAVE_NUMBA  # one place decides: numba installed and SWARM_ENV_DISABLE_NUMBA unset
from swarm_env.kernels.qp import ACTIVE_TOL, FEAS_TOL, _solve_one, _solve_one_dual, compiled  # noqa: F401  (the scalar solver in Python, for tests)

__all__ = ["ACTIVE_TOL", "FEAS_TOL", "HAVE_NUMBA", "STATUS", "compiled", "solve_batch"]

Array = NDArray[np.float64]

#: Status codes per robot: what the solver did.
STATUS = {0: "unconstrained", 1: "optimal", 2: "relaxed"}


# --------------------------------------------------------------------------- numpy path
def _solve_all_numpy(A, b, valid, soft, u_hat, umax, rho, chunk: int = 4096):
    """Vectorized candidate enumeration, in chunks of robots to bound memory (about 256 MB per chunk:
    each robot has M (M - 1) / 2 vertex candidates checked against M rows, so a robot with hundreds
    of rows, e.g. the sampled condition in a large swarm, is solved a few at a time; use numba there)."""
    R, M, _ = A.shape
    chunk = max(1, min(chunk, int(256e6 // (8 * 2 * (M * (M - 1) // 2 + M + 1) * max(M, 1)))))
    out = np.empty((R, 2))
    status = np.zeros(R, dtype=np.int8)
    iu, ju = np.triu_indices(M, k=1)
    for start in range(0, R, chunk):
        sl = slice(start, min(start + chunk, R))
        a, bb, ok, uh = A[sl], np.where(valid[sl], b[sl], np.inf), valid[sl], u_hat[sl]
        viol = np.einsum("rmk,rk->rm", a, uh) - bb  # (r, M)
        proj = uh[:, None, :] - np.where(viol > 0, viol, 0.0)[..., None] * a  # (r, M, 2)
        a_k, a_j = a[:, iu], a[:, ju]
        det = a_k[..., 0] * a_j[..., 1] - a_k[..., 1] * a_j[..., 0]
        good = (np.abs(det) >= 1e-12) & ok[:, iu] & ok[:, ju] & ((viol[:, iu] > 0) | (viol[:, ju] > 0))
        sdet = np.where(good, det, 1.0)
        b_k, b_j = np.where(good, bb[:, iu], 0.0), np.where(good, bb[:, ju], 0.0)
        vert = np.stack([(b_k * a_j[..., 1] - a_k[..., 1] * b_j) / sdet, (a_k[..., 0] * b_j - b_k * a_j[..., 0]) / sdet], -1)
        cands = np.concatenate([uh[:, None, :], proj, vert], axis=1)  # (r, C, 2)
        usable = np.concatenate([np.ones((len(uh), 1), bool), ok & (viol > 0), good], axis=1)
        lhs = np.einsum("rck,rmk->rcm", cands, a)
        feas = usable & np.all(lhs <= bb[:, None, :] + FEAS_TOL * (1.0 + np.abs(np.where(ok, b[sl], 0.0)))[:, None, :], axis=2)
        cost = np.where(feas, ((cands - uh[:, None, :]) ** 2).sum(-1), np.inf)
        best = np.argmin(cost, axis=1)
        rows = np.arange(len(uh))
        out[sl] = cands[rows, best]
        st = np.where(best == 0, 0, 1).astype(np.int8)
        infeasible = ~np.isfinite(cost[rows, best])
        st[infeasible] = 2
        for r in np.nonzero(infeasible)[0]:  # rare: u = 0 if it is feasible (degenerate cone), else the relaxation
            g = start + r
            if np.all(~valid[g] | (b[g] >= -FEAS_TOL * (1.0 + np.abs(b[g])))):
                out[g] = 0.0
                st[r] = 1
                continue
            out[g] = _kernels._relaxed_solve(A[g], b[g], soft[g], u_hat[g, 0], u_hat[g, 1], umax, rho)
        status[sl] = st
    lhs = np.einsum("rmk,rk->rm", A, out)
    n_active = (valid & (lhs >= b - ACTIVE_TOL * (1.0 + np.abs(b)))).sum(-1)
    return out, status, n_active


def solve_batch(
    A: Array,
    b: Array,
    valid: NDArray[np.bool_],
    soft: NDArray[np.bool_],
    u_hat: Array,
    umax: float | None,
    rho: float,
    use_numba: bool | None = None,
) -> tuple[Array, NDArray[np.int8], NDArray[np.int64]]:
    """Solve R QPs: rows A (R, M, 2) (unit normals), b (R, M), u_hat (R, 2).

    Returns (u (R, 2), status (R,) with codes in :data:`STATUS`, n_active (R,)).
    """
    umax_f = math.inf if umax is None else float(umax)
    use = HAVE_NUMBA if use_numba is None else use_numba
    if use and not HAVE_NUMBA:
        raise ValueError("use_numba=True needs numba: pip install 'swarm-env[fast]'")
    A = np.ascontiguousarray(A, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    soft = np.ascontiguousarray(soft, dtype=np.bool_)
    u_hat = np.ascontiguousarray(u_hat, dtype=np.float64)
    if use:
        R = A.shape[0]
        out = np.empty((R, 2))
        status = np.empty(R, dtype=np.int8)
        n_active = np.empty(R, dtype=np.int64)
        kernels = compiled()
        kernel = jit.pick((kernels["parallel"], kernels["serial"]), R)
        kernel(A, b, valid, soft, u_hat, umax_f, float(rho), out, status, n_active)
        return out, status, n_active
    return _solve_all_numpy(A, b, valid, soft, u_hat, umax_f, float(rho))
