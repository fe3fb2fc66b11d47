"""The fused CBF kernel robot by robot: each robot's rows built in a scratch buffer and its QP solved, in one pass.

The numpy constraint builder (:func:`swarm_env.cbf.constraints.cbf_rows`) materialises
(batch, robots, robots) pair arrays, sorts neighbours and gathers them; at large batches that costs
far more than the QP solve itself. This kernel computes the same rows (:mod:`swarm_env.kernels.cbf`;
neighbours in index order instead of nearest-first, which does not change the QP) and runs the same
scalar solver. Any condition, any swarm size (with a neighbour list, each robot visits only its
listed neighbours), obstacles as rows built in numpy.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from swarm_env.kernels import cbf, jit
from swarm_env.kernels.cbf import ROUNDOFF_BAND, CBFParams

__all__ = ["Neighbours", "kernels"]

prange = range  # numba.prange once compiled


class Neighbours(NamedTuple):
    """Which robots each robot visits: with ``listed``, robot r = b N + i visits ``nbr[ptr[r]:ptr[r + 1]]``
    (in index order); else every robot of its swarm. ``max_rows``: rows a robot's scratch buffer holds."""

    listed: bool
    ptr: NDArray[np.int64]
    nbr: NDArray[np.int64]
    max_rows: int


def _robot_rows(  # pragma: no cover - compiled by numba
    pos, vel, b, i, g, prm, lo, cnt, nbr, listed, limit, obs_n, obs_b, obs_h, obs_ok, A, bb, valid, soft, hrow
):
    """Robot i's rows into the scratch buffer: one per neighbour that gives one, then one per obstacle
    in range. Returns (the number of rows, whether u = 0 satisfies them all, whether a pair's h is below
    -ROUNDOFF_BAND: the robot is outside the safe set, whether or not that pair's row is kept)."""
    xi, yi = pos[b, i, 0], pos[b, i, 1]
    vxi, vyi = vel[b, i, 0], vel[b, i, 1]
    lam = min(g * prm.T_c, 1.0)
    r_v2 = prm.r_v * prm.r_v
    k = 0
    zero_ok = True
    unsafe = False
    for jj in range(cnt):
        j = nbr[lo + jj] if listed else jj
        if j == i:
            continue
        dx = pos[b, j, 0] - xi
        dy = pos[b, j, 1] - yi
        qx = vel[b, j, 0] - vxi
        qy = vel[b, j, 1] - vyi
        d2 = dx * dx + dy * dy
        if prm.condition == 0:  # the paper's eq. (12), neighbours within r_v
            if d2 > r_v2:
                continue
            nx, ny, rhs, h = cbf.paper_row(dx, dy, d2, qx, qy, g, prm)
        else:
            keep, nx, ny, rhs, h = cbf.sampled_row(dx, dy, d2, qx, qy, lam, limit, 1.0 if j > i else -1.0, prm)
            if h < -ROUNDOFF_BAND:
                unsafe = True
            if not keep:
                continue
        A[k, 0] = nx
        A[k, 1] = ny
        bb[k] = rhs
        hrow[k] = h
        valid[k] = True
        soft[k] = True
        if h < -ROUNDOFF_BAND:
            unsafe = True
        if not cbf.zero_passes(rhs):
            zero_ok = False
        k += 1
    for o in range(obs_ok.shape[2]):
        if obs_ok[b, i, o]:
            A[k, 0] = obs_n[b, i, o, 0]
            A[k, 1] = obs_n[b, i, o, 1]
            bb[k] = obs_b[b, i, o]
            hrow[k] = obs_h[b, i, o]
            valid[k] = True
            soft[k] = True
            if not cbf.zero_passes(bb[k]):
                zero_ok = False
            k += 1
    return k, zero_ok, unsafe


def _screen_rows(A, bb, valid, soft, hrow, k, un0, un1, unorm, prm):  # pragma: no cover - compiled by numba
    """The sampled condition's exact screening (:func:`swarm_env.cbf.constraints.screen_radius`) when
    u = 0 is feasible: u_f = t u_nom is feasible for the largest t in [0, 1] the rows and the box
    allow, so ||u* - u_nom|| <= rho = (1 - t) ||u_nom|| and n . u* <= n . u_nom + rho: rows with a
    larger right-hand side are slack and dropped. Returns the number of rows kept (first in the buffer)."""
    t_f = 1.0
    for e in range(k):
        nu = A[e, 0] * un0 + A[e, 1] * un1
        if nu > 0.0 and bb[e] < t_f * nu:
            t_f = max(bb[e], 0.0) / nu
    if prm.box:
        big = max(abs(un0), abs(un1))
        if big > prm.umax:
            t_f = min(t_f, prm.umax / big)
    rho_s = (1.0 - t_f) * unorm * (1.0 + 1e-9) + 1e-9
    kk = 0
    for e in range(k):
        if bb[e] < A[e, 0] * un0 + A[e, 1] * un1 + rho_s:
            A[kk, 0] = A[e, 0]
            A[kk, 1] = A[e, 1]
            bb[kk] = bb[e]
            hrow[kk] = hrow[e]
            kk += 1
    for e in range(kk, k):
        valid[e] = False
        soft[e] = False
        bb[e] = 1.0
        hrow[e] = math.inf
    return kk


def _robot_loop(state, params, obs, nb, out):  # pragma: no cover - compiled by numba
    """Every robot's rows and QP, 32 robots per parallel task. The arguments are plain tuples in the
    layouts of :class:`~swarm_env.kernels.cbf.CBFState`, ``CBFParams``, ``ObstacleRows``,
    :class:`Neighbours` and ``QPOut`` (see :mod:`swarm_env.kernels` for why plain).

    The sampled condition skips, on a first pass, rows whose right-hand side reaches 2 ||u_nom||:
    they are slack when u = 0 is feasible (:mod:`swarm_env.cbf.constraints`). That pass is redone
    without the limit if u = 0 turns out infeasible (an unsafe state, rare).
    """
    prm = CBFParams(*params)
    pos, vel, u_nom, gamma = state[0], state[1], state[2], state[3]
    obs_n, obs_b, obs_h, obs_ok = obs[0], obs[1], obs[2], obs[3]
    listed, ptr, nbr, M = nb[0], nb[1], nb[2], nb[3]
    out_u, status, n_active, n_cons, min_h, unsafe = out[0], out[1], out[2], out[3], out[4], out[5]
    B, N = pos.shape[0], pos.shape[1]
    n_all = B * N
    CH = 32  # robots per task: the scratch rows are allocated once per chunk, not per robot
    for c in prange((n_all + CH - 1) // CH):
        A = np.zeros((M, 2))
        bb = np.ones(M)
        valid = np.zeros(M, dtype=np.bool_)
        soft = np.zeros(M, dtype=np.bool_)
        hrow = np.full(M, math.inf)
        thr = np.empty(M)  # the enumeration's feasibility thresholds
        for r in range(c * CH, min(n_all, (c + 1) * CH)):
            b = r // N
            i = r - b * N
            g = gamma[b]
            raw0 = u_nom[b, i, 0]
            raw1 = u_nom[b, i, 1]
            # the QP projects the input the actuator can apply: the nominal clipped to the box (umax = inf: no box)
            un0 = min(max(raw0, -prm.umax), prm.umax)
            un1 = min(max(raw1, -prm.umax), prm.umax)
            unorm = math.sqrt(un0 * un0 + un1 * un1)
            limit = 2.0 * unorm * (1.0 + 1e-12) + 1e-12 if prm.condition == 1 else math.inf
            lo = ptr[r] if listed else 0
            cnt = ptr[r + 1] - lo if listed else N
            k, zero_ok, out_of_set = _robot_rows(
                pos, vel, b, i, g, prm, lo, cnt, nbr, listed, limit, obs_n, obs_b, obs_h, obs_ok, A, bb, valid, soft, hrow
            )
            if not zero_ok and limit < math.inf:
                k, zero_ok, out_of_set = _robot_rows(
                    pos, vel, b, i, g, prm, lo, cnt, nbr, listed, math.inf, obs_n, obs_b, obs_h, obs_ok, A, bb, valid, soft, hrow
                )
            if prm.condition == 1 and zero_ok and k > 0:
                k = _screen_rows(A, bb, valid, soft, hrow, k, un0, un1, unorm, prm)
            u0, u1, st, cnt_active, nk, mh = cbf.solve_robot(A, bb, valid, soft, hrow, thr, k, prm, un0, un1)
            if st == 0 and (un0 != raw0 or un1 != raw1):
                st = 1  # the clipped input was kept: the box constrained it
            out_u[b, i, 0] = u0
            out_u[b, i, 1] = u1
            status[b, i] = st
            n_active[b, i] = cnt_active
            n_cons[b, i] = nk
            min_h[b, i] = mh
            unsafe[b, i] = out_of_set or mh < -ROUNDOFF_BAND  # mh: the obstacle rows (and the paper's pair rows)


@functools.cache
def kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the robot loop (after the helpers it inlines)."""
    cbf.inlined()
    g = globals()
    jit.bind_prange(g)
    for name in ("_robot_rows", "_screen_rows"):
        g[name] = jit.inline(g[name])
    return jit.jit_variants(_robot_loop)
