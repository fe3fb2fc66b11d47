"""Fused numba kernel: build every robot's CBF rows *and* solve its QP in one pass.

The numpy constraint builder (:func:`swarm_env.cbf.constraints.cbf_rows`) materialises
(batch, robots, robots) pair arrays, sorts neighbours and gathers them; at large batches that costs
~15x more than the QP solve itself. This kernel computes the same rows (same formulas, same unit
normalisation, same order of box rows; neighbours in index order instead of nearest-first, which
does not change the QP) robot by robot in a scratch buffer and runs the same scalar solver
(:func:`swarm_env.cbf.qp._solve_violated`: :func:`swarm_env.cbf.qp._solve_one` past its check of
u_hat, for rows that are all valid, as every row here is). The tests check it against the numpy builder + solver.
Obstacle rows (one per obstacle in range), which need the user's Python obstacle objects, are built in
numpy (:func:`swarm_env.cbf.constraints.obstacle_rows`) and passed in.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import numpy as np

from swarm_env import _accel
from swarm_env.cbf import qp
from swarm_env.cbf.constraints import ROUNDOFF_BAND  # read by numba at compile time
from swarm_env.cbf.qp import ACTIVE_TOL, FEAS_TOL

__all__ = ["AVAILABLE", "filter_fused"]

AVAILABLE = qp.HAVE_NUMBA
prange = range  # numba.prange once compiled
_solve_violated: Any = None  # the numba dispatchers of qp, bound by _kernels()
_solve_one_dual: Any = None
_count_active: Any = None
_solve_and_store: Any = None  # the numba dispatcher of _solve_and_store_py
_paper_row: Any = None  # the numba dispatcher of _paper_row_py
_pair_terms: Any = None  # _accel's pair terms (eq. 4), for the paper kernel's forces
_ONE_THREAD = False  # NUMBA_NUM_THREADS=1 was asked for (a sweep worker), set by _kernels()


def _paper_row_py(dx, dy, d2, qx, qy, T_c, a, m, g, r_s):  # pragma: no cover - compiled by numba
    """The paper's row (eq. 12) of robot i for neighbour j, from x_ij = (dx, dy), d2 = |x_ij|^2 and
    v_ij = (qx, qy): (n_x, n_y, right-hand side, h). Shared, inlined, by the kernels below."""
    rr = max(math.sqrt(d2), 1e-12)
    nx = dx / rr
    ny = dy / rr
    s = qx * nx + qy * ny
    h = rr + s * T_c - r_s
    lfh = s + (T_c / rr) * (qx * qx + qy * qy - s * s) - a * T_c * s
    rhs = (m / (2.0 * T_c)) * (lfh + g * h)
    return nx, ny, rhs, h


def _loop(
    pos,
    vel,
    u_nom,
    gamma,
    T_c,
    m,
    a,
    r_s,
    r_v,
    umax,
    rho,
    box,
    obs_n,
    obs_b,
    obs_h,
    obs_ok,
    out,
    status,
    n_active,
    n_cons,
    min_h,
    condition,
    c_v,
    c_u,
    k_z,
    tau,
    sparse,
    ptr,
    nbr,
    M,
    shortcut,
):  # pragma: no cover
    B, N = pos.shape[0], pos.shape[1]
    r_v2 = r_v * r_v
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
            k = 0
            g = gamma[b]
            xi, yi = pos[b, i, 0], pos[b, i, 1]
            vxi, vyi = vel[b, i, 0], vel[b, i, 1]
            lam = min(g * T_c, 1.0)
            relax = 1.0 - lam
            un0 = u_nom[b, i, 0]
            un1 = u_nom[b, i, 1]
            unorm = math.sqrt(un0 * un0 + un1 * un1)
            # sampled: rows with rhs >= 2 ||u_nom|| are slack when u = 0 is feasible (module docstring of
            # constraints); they are skipped on a first pass, which is redone without that limit if u = 0
            # turns out infeasible (an unsafe state, rare)
            limit = 2.0 * unorm * (1.0 + 1e-12) + 1e-12 if condition == 1 else math.inf
            zero_ok = True
            lo = ptr[r] if sparse else 0
            cnt = ptr[r + 1] - lo if sparse else N
            for _attempt in range(2):
                k = 0
                zero_ok = True
                for jj in range(cnt):
                    j = nbr[lo + jj] if sparse else jj  # the neighbour list is in index order, like the dense loop
                    if j == i:
                        continue
                    dx = pos[b, j, 0] - xi
                    dy = pos[b, j, 1] - yi
                    qx = vel[b, j, 0] - vxi
                    qy = vel[b, j, 1] - vyi
                    d2 = dx * dx + dy * dy
                    if condition == 0:  # the paper's eq. (12), neighbours within r_v
                        if d2 > r_v2:
                            continue
                        nx, ny, rhs, h = _paper_row(dx, dy, d2, qx, qy, T_c, a, m, g, r_s)
                    else:  # sampled-data condition on the coasting segment [x_ij, z_ij]
                        zx = tau * qx
                        zy = tau * qy
                        dd = zx * zx + zy * zy
                        if limit < math.inf:  # lower bound of rhs: lam (||c|| - r_s) / (2 k_z), ||c|| >= ||p|| - ||zeta - p||
                            lb = lam * (math.sqrt(d2) - math.sqrt(dd) - r_s) / (2.0 * k_z)
                            if lb >= limit:
                                continue
                        t = 0.0
                        if dd > 0.0:
                            t = min(max(-(dx * zx + dy * zy) / dd, 0.0), 1.0)
                        cx = dx + t * zx
                        cy = dy + t * zy
                        nc = math.sqrt(cx * cx + cy * cy)
                        if nc > 1e-12:
                            nx = cx / nc
                            ny = cy / nc
                        else:
                            nx = 1.0
                            ny = 0.0
                        R = r_s + relax * (nc - r_s)
                        if nc >= r_s - ROUNDOFF_BAND and R > nc:
                            R = nc  # at the boundary up to round-off: keep the distance (u = 0 stays feasible)
                        # n . y - ||c|| >= 0 for every point y of the segment: clamp its rounding at 0
                        ex = max(nx * (dx + c_v * qx) + ny * (dy + c_v * qy) - nc, 0.0)
                        ez = max(nx * (dx + zx) + ny * (dy + zy) - nc, 0.0)
                        rx = (ex + (nc - R)) / (2.0 * c_u)
                        rz = (ez + (nc - R)) / (2.0 * k_z)
                        rhs = min(rx, rz)
                        h = nc - r_s
                        if rhs >= umax * (abs(nx) + abs(ny)) or rhs >= limit:
                            continue  # cannot bind inside the actuator box, or slack
                    A[k, 0] = nx
                    A[k, 1] = ny
                    bb[k] = rhs
                    hrow[k] = h
                    valid[k] = True
                    soft[k] = True
                    if rhs < 0.0:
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
                        if bb[k] < 0.0:
                            zero_ok = False
                        k += 1
                if zero_ok or limit == math.inf:
                    break
                limit = math.inf
            if condition == 1 and zero_ok and k > 0:
                # exact screening (constraints.screen_radius): u_f = t u_nom is feasible for the largest
                # t in [0, 1] the rows and the box allow, so ||u* - u_nom|| <= rho = (1 - t) ||u_nom||
                # and n . u* <= n . u_nom + rho: rows with a larger right-hand side are slack
                t_f = 1.0
                for e in range(k):
                    nu = A[e, 0] * un0 + A[e, 1] * un1
                    if nu > 0.0 and bb[e] < t_f * nu:
                        t_f = max(bb[e], 0.0) / nu
                if box:
                    big = max(abs(un0), abs(un1))
                    if big > umax:
                        t_f = min(t_f, umax / big)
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
                k = kk
            _solve_and_store(
                A,
                bb,
                valid,
                soft,
                hrow,
                thr,
                k,
                box,
                umax,
                un0,
                un1,
                rho,
                condition,
                out,
                status,
                n_active,
                n_cons,
                min_h,
                b,
                i,
                shortcut,
            )


def _solve_and_store_py(
    A, bb, valid, soft, hrow, thr, k, box, umax, un0, un1, rho, condition, out, status, n_active, n_cons, min_h, b, i, shortcut
):  # pragma: no cover
    """One robot's QP from its k CBF rows in the scratch buffer: the box rows appended, solved, stored.

    A robot whose nominal input already satisfies every row (most of them) is found, and its active
    rows counted, in one pass over the rows, with the solvers' own tests: the same status, input and
    count as the solver's first check followed by :func:`swarm_env.cbf.qp._count_active`.

    ``shortcut`` (the paper's condition, whose solver enumerates candidates): when the nominal input
    is inside the actuator box by more than ``margin``, the QP is first solved without the four box
    rows. Its answer is kept if it is a candidate strictly inside the box, closer to the nominal
    input than the box's nearest edge: then it is also the enumeration's answer with the box rows,
    bit for bit. The box rows only add candidates on the box edges, which are farther (their computed
    coordinate is +-u_max to two roundings, far inside the margin), and only remove candidates outside
    the box; the others keep their order and their computed values. Otherwise (a rare, large input)
    the full QP is solved. The box rows are counted in n_constraints either way."""
    mh = math.inf
    for e in range(k):
        if hrow[e] < mh:
            mh = hrow[e]
    if shortcut and box and condition == 0:
        margin = 1e-6 * (1.0 + umax)  # >> the solvers' tolerances on a box row, 1e-7 (1 + u_max)
        gap = umax - max(abs(un0), abs(un1))
        if gap > 2.0 * margin:
            feasible = True
            cnt = 0
            for e in range(k):
                if valid[e]:
                    lhs = A[e, 0] * un0 + A[e, 1] * un1
                    ab = 1.0 + abs(bb[e])
                    if lhs > bb[e] + FEAS_TOL * ab:  # qp._feasible
                        feasible = False
                    if lhs >= bb[e] - ACTIVE_TOL * ab:  # qp._count_active
                        cnt += 1
            done = feasible
            if feasible:
                u0, u1, st = un0, un1, 0
            else:
                u0, u1, st = _solve_violated(A, bb, valid, soft, k, un0, un1, umax, rho, thr)
                lim = gap - margin
                # status 1 and not the u = 0 backup (taken when no candidate is feasible: with the box,
                # a box vertex could be); inside the box; cheaper than any point on its edges
                done = (
                    st == 1
                    and not (u0 == 0.0 and u1 == 0.0)
                    and max(abs(u0), abs(u1)) < umax - margin
                    and (u0 - un0) ** 2 + (u1 - un1) ** 2 < lim * lim * (1.0 - 1e-9)
                )
                if done:
                    cnt = _count_active(A[:k], bb[:k], valid[:k], u0, u1)
            if done:
                out[b, i, 0] = u0
                out[b, i, 1] = u1
                status[b, i] = st
                n_active[b, i] = cnt
                n_cons[b, i] = k + 4
                min_h[b, i] = mh
                return
    if box:
        for e in range(4):
            A[k, 0] = 1.0 if e == 0 else (-1.0 if e == 1 else 0.0)
            A[k, 1] = 1.0 if e == 2 else (-1.0 if e == 3 else 0.0)
            bb[k] = umax
            valid[k] = True
            soft[k] = False  # the box is hard (the scratch buffer is reused across robots)
            k += 1
    feasible = True
    cnt = 0
    for e in range(k):
        if valid[e]:
            lhs = A[e, 0] * un0 + A[e, 1] * un1
            ab = 1.0 + abs(bb[e])
            if condition == 0:
                if lhs > bb[e] + FEAS_TOL * ab:  # qp._feasible
                    feasible = False
            elif lhs - bb[e] > FEAS_TOL * ab:  # qp._solve_one_dual's test of a violated row
                feasible = False
            if lhs >= bb[e] - ACTIVE_TOL * ab:  # qp._count_active
                cnt += 1
    if feasible:
        u0, u1, st = un0, un1, 0
    else:
        if condition == 0:  # the paper's condition keeps the enumeration (bit-identical to earlier releases)
            u0, u1, st = _solve_violated(A, bb, valid, soft, k, un0, un1, umax, rho, thr)
        else:
            u0, u1, st = _solve_one_dual(A[:k], bb[:k], valid[:k], soft[:k], un0, un1, umax, rho)
        cnt = _count_active(A[:k], bb[:k], valid[:k], u0, u1)
    out[b, i, 0] = u0
    out[b, i, 1] = u1
    status[b, i] = st
    n_active[b, i] = cnt
    n_cons[b, i] = k
    min_h[b, i] = mh


def _paper_swarm_loop(
    pos,
    vel,
    u_nom,
    gamma,
    T_c,
    m,
    a,
    r_s,
    r_v,
    umax,
    rho,
    box,
    obs_n,
    obs_b,
    obs_h,
    obs_ok,
    out,
    status,
    n_active,
    n_cons,
    min_h,
    shortcut,
    forces,
    on,
    act,
    scale,
    residual,
    f_P,
    k_F,
    r_c,
    r_coll,
    f_F,
    min_d,
    coll,
    slot,
    u_all,
    u_nom_on,
):  # pragma: no cover
    """The paper's rows (eq. 12) for small swarms, one swarm per task, each pair's row computed once.

    Robot j's row for neighbour i is robot i's row for j with the normal negated: x_ji = -x_ij and
    v_ji = -v_ij exactly in floating point, so the distance, h, the Lie derivative and the right-hand
    side are the same numbers and the normal is exactly -n. Each pair's two rows are appended to the
    two robots' own row lists as the pair loop meets it; since the outer loop runs over i in index
    order, robot j receives its rows of i < j (ascending) before those of i > j (ascending): the rows
    in index order, as :func:`_loop` builds them, so the same rows and the same solutions, without a
    second pass over all pairs to gather them (the kernel ran 1.4x faster on 20 states of a Case 2 sweep batch).

    ``forces`` (the pipeline's step, :func:`paper_step`): the same pair loop also sums the base
    model's pair term, with :func:`swarm_env._accel._pair_loop`'s operations in its order (into
    ``f_F``, ``min_d``, ``coll``), and each robot's nominal input is formed here as the pipeline's
    action map does, u_nom = (f_F + f_P) + scale a for ``residual`` swarms, scale a otherwise
    (written to ``u_nom``); only the swarms ``on`` get rows and a QP, the others keep u = u_nom.
    Then the QPs' outputs (``out`` and the counts) are those of the swarms ``on`` only, in batch order
    (swarm b's at ``slot[b]``: the filter's report without a gather), with their nominal inputs in
    ``u_nom_on``, and ``u_all`` (batch, robots, 2) is every swarm's input.
    Without ``forces`` ``u_nom`` is the input and every swarm is filtered. Returns 0, or (``forces``)
    2 if a position or velocity is not finite, else 1 if a u_nom is not finite (that swarm is not
    solved then).

    The pair term, eq. (4)'s coefficient and the row are functions of :mod:`swarm_env._accel` and of
    this module inlined here: numba's on-disk cache does not see an edit of an inlined function in
    another module, so after editing ``_accel`` clear the caches (``find swarm_env -name '*.nb[ic]'
    -delete``) before comparing this kernel with the pair kernel (an installed release is compiled
    afresh: its files are new).
    """
    B, N = pos.shape[0], pos.shape[1]
    r_v2 = r_v * r_v
    t2 = max(r_v2, r_coll * r_coll)
    kc = -k_F / r_c
    n_obs = obs_ok.shape[2]
    M = N - 1 + n_obs + 4
    CH = 16  # swarms per task: the row lists are allocated once per chunk
    n_bad = 0
    n_bad_state = 0
    for c in prange((B + CH - 1) // CH):
        rows_A = np.empty((N, M, 2))  # robot i's rows: rows_A[i, :cnt[i]], rows_b, rows_h
        rows_b = np.empty((N, M))
        rows_h = np.empty((N, M))
        cnt = np.zeros(N, dtype=np.int64)
        valid = np.ones(M, dtype=np.bool_)  # every listed row is valid ...
        soft = np.ones(M, dtype=np.bool_)  # ... and soft, but for the box rows _solve_and_store appends
        thr = np.empty(M)  # the enumeration's feasibility thresholds
        for b in range(c * CH, min(B, (c + 1) * CH)):
            g = gamma[b]
            rows = on[b] if forces else True
            md2 = math.inf
            nc = 0
            for i in range(N):
                cnt[i] = 0
                if forces:
                    f_F[b, i, 0] = 0.0
                    f_F[b, i, 1] = 0.0
            for i in range(N):
                xi, yi = pos[b, i, 0], pos[b, i, 1]
                vxi, vyi = vel[b, i, 0], vel[b, i, 1]
                fx = 0.0
                fy = 0.0
                if forces:
                    fx = f_F[b, i, 0]
                    fy = f_F[b, i, 1]
                for j in range(i + 1, N):
                    dx = pos[b, j, 0] - xi
                    dy = pos[b, j, 1] - yi
                    d2 = dx * dx + dy * dy
                    if forces:  # _accel._pair_loop's pair step (its writes stay in the loop: see there)
                        if d2 < md2:
                            md2 = d2
                        hit, force, cx, cy = _pair_terms(dx, dy, d2, t2, r_v2, r_v, r_coll, r_c, kc)
                        nc += hit
                        if force:
                            fx += cx
                            fy += cy
                            f_F[b, j, 0] -= cx
                            f_F[b, j, 1] -= cy
                    if d2 > r_v2 or not rows:
                        continue
                    nx, ny, rhs, h = _paper_row(dx, dy, d2, vel[b, j, 0] - vxi, vel[b, j, 1] - vyi, T_c, a, m, g, r_s)
                    k = cnt[i]
                    rows_A[i, k, 0] = nx
                    rows_A[i, k, 1] = ny
                    rows_b[i, k] = rhs
                    rows_h[i, k] = h
                    cnt[i] = k + 1
                    k = cnt[j]
                    rows_A[j, k, 0] = -nx
                    rows_A[j, k, 1] = -ny
                    rows_b[j, k] = rhs
                    rows_h[j, k] = h
                    cnt[j] = k + 1
                if forces:
                    f_F[b, i, 0] = fx
                    f_F[b, i, 1] = fy
            if forces:
                min_d[b] = math.sqrt(md2)
                coll[b] = nc
                bad = False
                for i in range(N):
                    for e in range(2):
                        ua = scale * act[b, i, e]
                        if residual[b]:
                            ua = (f_F[b, i, e] + f_P[b, i, e]) + ua
                        u_nom[b, i, e] = ua
                        if not math.isfinite(ua):
                            bad = True
                        if not (math.isfinite(pos[b, i, e]) and math.isfinite(vel[b, i, e])):
                            n_bad_state += 1  # (SafetyFilter.filter checks this before calling the kernel)
                            bad = True
                if bad:
                    n_bad += 1
                if not rows or bad:
                    for i in range(N):
                        u_all[b, i, 0] = u_nom[b, i, 0]
                        u_all[b, i, 1] = u_nom[b, i, 1]
                    continue
            s = slot[b] if forces else b
            for i in range(N):
                k = cnt[i]
                for o in range(n_obs):
                    if obs_ok[b, i, o]:
                        rows_A[i, k, 0] = obs_n[b, i, o, 0]
                        rows_A[i, k, 1] = obs_n[b, i, o, 1]
                        rows_b[i, k] = obs_b[b, i, o]
                        rows_h[i, k] = obs_h[b, i, o]
                        k += 1
                _solve_and_store(
                    rows_A[i],
                    rows_b[i],
                    valid,
                    soft,
                    rows_h[i],
                    thr,
                    k,
                    box,
                    umax,
                    u_nom[b, i, 0],
                    u_nom[b, i, 1],
                    rho,
                    0,
                    out,
                    status,
                    n_active,
                    n_cons,
                    min_h,
                    s,
                    i,
                    shortcut,
                )
                if forces:
                    for e in range(2):
                        u_all[b, i, e] = out[s, i, e]
                        u_nom_on[s, i, e] = u_nom[b, i, e]
                for e in range(k, min(k + 4, M)):
                    soft[e] = True  # undo the box rows' soft = False for the next robot
    return 2 if n_bad_state else (1 if n_bad else 0)


@functools.cache
def _kernels() -> dict[str, tuple[Any, Any]]:
    """Compile the fused kernels on first use (after qp's scalar solver, which they call)."""
    dispatchers = qp.compiled()
    numba = _accel.load_numba()
    g = globals()
    g["prange"] = numba.prange
    g["_solve_violated"] = dispatchers["solve_violated"]
    g["_solve_one_dual"] = dispatchers["solve_one_dual"]
    g["_count_active"] = dispatchers["count_active"]
    g["_solve_and_store"] = numba.njit(cache=True, inline="always")(_solve_and_store_py)  # see qp._INLINE
    g["_paper_row"] = numba.njit(cache=True, inline="always")(_paper_row_py)
    g["_pair_terms"] = _accel.pair_terms()
    # asked for explicitly (the sweep's workers do), not a one-core machine's default: callers that use
    # the filter from several Python threads keep the serial build on small batches there
    g["_ONE_THREAD"] = os.environ.get("NUMBA_NUM_THREADS", "").strip() == "1" and numba.config.NUMBA_NUM_THREADS == 1
    return {"robots": _accel.jit_variants(_loop), "paper_swarms": _accel.jit_variants(_paper_swarm_loop)}


@functools.cache
def _no_forces() -> tuple:
    """The paper kernel's trailing arguments without its forces part (of the types the step passes;
    never written to without ``forces``, so shared by every call)."""
    b1, f3, i1 = np.zeros(1, dtype=np.bool_), np.zeros((1, 1, 2)), np.zeros(1, dtype=np.int64)
    return False, b1, f3, 1.0, b1, f3, 0.0, 1.0, 0.0, f3, np.zeros(1), i1, i1, f3, f3


def paper_step(config, pos, vel, actions, scale, residual, on, slot, gamma, f_P, *, box, rho, box_shortcut=True):
    """(Internal: the pipeline's step, which has checked the arguments' shapes and types; numba does not
    check bounds.) One pipeline step's pair terms, nominal inputs and paper-condition QPs in one pass (dense swarms
    without obstacles): :func:`_paper_swarm_loop` with ``forces``.

    ``actions`` (batch, robots, 2) in action units, ``scale`` newtons per unit, ``residual`` and ``on``
    (batch,) flags (a correction to the base model; behind the filter), ``slot`` (batch,) each swarm's
    rank among the swarms ``on``, ``gamma`` (batch,) (read where ``on``), ``f_P`` the base model's field
    term. Returns ``(u_nom, u, (u_nom, u_safe, status, n_active, n_cons, min_h) of the swarms on,
    (f_F, min_d, collisions))`` with the bits of the separate path (:meth:`SwarmCore.pair_summary`,
    the pipeline's action map, :func:`filter_fused`); u = u_nom on the swarms not ``on``. Raises
    ``ValueError`` if the state or a nominal input is not finite.
    """
    from swarm_env.core import COLLISION_TOL

    if config.obstacles:
        raise ValueError("paper_step is the obstacle-free kernel (obstacle rows and f_O come from numpy)")
    bsz, n, _ = pos.shape
    n_on = int(np.count_nonzero(on))
    out = np.empty((n_on, n, 2))
    u_nom = np.empty((bsz, n, 2))
    u_all = np.empty((bsz, n, 2))
    u_nom_on = np.empty((n_on, n, 2))
    status = np.empty((n_on, n), dtype=np.int8)
    n_active = np.empty((n_on, n), dtype=np.int64)
    n_cons = np.empty((n_on, n), dtype=np.int64)
    min_h = np.empty((n_on, n))
    f_F = np.empty((bsz, n, 2))
    min_d = np.empty(bsz)
    coll = np.empty(bsz, dtype=np.int64)
    e3, e4 = np.zeros((bsz, n, 0)), np.zeros((bsz, n, 0, 2))
    kernels = _kernels()
    par = bsz * n >= _accel.PARALLEL_MIN_ROBOTS
    bad = kernels["paper_swarms"][0 if par or _ONE_THREAD else 1](
        pos,
        vel,
        u_nom,
        gamma,
        float(config.T_c),
        float(config.m),
        float(config.eta / config.m),
        float(config.r_s),
        float(config.r_v),
        math.inf if not box else float(config.u_max),
        float(rho),
        bool(box),
        e4,
        e3,
        e3,
        np.zeros((bsz, n, 0), dtype=np.bool_),
        out,
        status,
        n_active,
        n_cons,
        min_h,
        bool(box_shortcut),
        True,
        on,
        actions,
        float(scale),
        residual,
        f_P,
        float(config.k_F),
        float(config.r_c),
        float(config.r_s - COLLISION_TOL),
        f_F,
        min_d,
        coll,
        slot,
        u_all,
        u_nom_on,
    )
    if bad == 2:
        raise ValueError("positions and velocities must be finite")
    if bad:
        raise ValueError("u_nominal must be finite (got NaN or inf: actions x action_scale, or the base model's input)")
    return u_nom, u_all, (u_nom_on, out, status, n_active, n_cons, min_h), (f_F, min_d, coll)


def filter_fused(
    config,
    pos,
    vel,
    u_nom,
    gamma,
    *,
    obstacle_distance,
    box,
    rho,
    condition="paper",
    neighbours=None,
    pair_table=None,
    box_shortcut=True,
):
    """Run the fused kernel; returns (u, status, n_active, n_constraints, min_h), each (batch, robots, ...).

    ``neighbours`` (a :class:`~swarm_env.neighbours.NeighbourPairs` whose radius covers every pair that can
    give a row, see :func:`swarm_env.cbf.constraints.row_radius`) makes each robot visit only its listed
    neighbours instead of all robots; the rows, in the same order, and so the solutions are the same.
    ``pair_table`` (default: without a list, for the paper's condition) runs :func:`_paper_swarm_loop`,
    which computes each pair's row once per swarm; ``False`` forces the robot-by-robot loop (same bits).
    ``box_shortcut`` (paper's condition) solves without the box rows first where that provably gives the
    same answer (:func:`_solve_and_store_py`); ``False`` always solves with them (same bits, slower).
    """
    if not AVAILABLE:
        raise RuntimeError("the fused CBF kernel needs numba: pip install 'swarm-env[fast]'")
    bsz, n, _ = pos.shape
    a = config.eta / config.m
    if config.obstacles:
        from swarm_env.cbf.constraints import obstacle_rows, sampled_obstacle_rows

        if condition == "paper":
            obs_n, obs_b, obs_h, obs_ok = obstacle_rows(config, pos, vel, gamma, obstacle_distance)
        else:
            u_box = float(config.u_max) if box else None
            obs_n, obs_b, obs_h, obs_ok = sampled_obstacle_rows(config, pos, vel, gamma, obstacle_distance, u_box)
    else:
        obs_n = np.zeros((bsz, n, 0, 2))
        obs_b = np.zeros((bsz, n, 0))
        obs_h = np.zeros((bsz, n, 0))
        obs_ok = np.zeros((bsz, n, 0), dtype=np.bool_)
    umax = math.inf if not box else float(config.u_max)
    from swarm_env.core import zoh_coefficients

    _, c_v, c_u = zoh_coefficients(config.m, config.eta, config.T_c)
    out = np.empty((bsz, n, 2))
    status = np.empty((bsz, n), dtype=np.int8)
    n_active = np.empty((bsz, n), dtype=np.int64)
    n_cons = np.empty((bsz, n), dtype=np.int64)
    min_h = np.empty((bsz, n))
    kernels = _kernels()
    par = bsz * n >= _accel.PARALLEL_MIN_ROBOTS
    if pair_table is None:
        pair_table = neighbours is None and condition == "paper"
    if pair_table:
        if neighbours is not None or condition != "paper":
            raise ValueError("pair_table=True is the dense kernel of the paper's condition (no neighbour list)")
        # numba's parallel build of this kernel runs faster than its serial build even on one thread
        # (measured at batch 1 / 8 / 160 x 20 robots: 7.7 / 42 / 500 us against 8.2 / 55 / 818 us; the
        # cause is in numba's compile pipeline, not understood): with one numba thread (a sweep worker,
        # NUMBA_NUM_THREADS=1) there is no thread pool to pay for, so it runs at every batch size (a
        # set_num_threads(1) at run time is not seen: the serial build runs there, as before)
        kernels["paper_swarms"][0 if par or _ONE_THREAD else 1](
            np.ascontiguousarray(pos, dtype=np.float64),
            np.ascontiguousarray(vel, dtype=np.float64),
            np.ascontiguousarray(u_nom, dtype=np.float64),
            np.ascontiguousarray(gamma, dtype=np.float64),
            float(config.T_c),
            float(config.m),
            float(a),
            float(config.r_s),
            float(config.r_v),
            umax,
            float(rho),
            bool(box),
            np.ascontiguousarray(obs_n),
            np.ascontiguousarray(obs_b),
            np.ascontiguousarray(obs_h),
            np.ascontiguousarray(obs_ok),
            out,
            status,
            n_active,
            n_cons,
            min_h,
            bool(box_shortcut),
            *_no_forces(),
        )
        return out, status, n_active, n_cons, min_h
    kernel = kernels["robots"][0 if par else 1]
    if neighbours is not None:
        ptr, nbr, m_rows = neighbours.ptr, neighbours.nbr, neighbours.max_degree + obs_ok.shape[2] + 4
    else:
        ptr, nbr, m_rows = np.zeros(1, np.int64), np.zeros(1, np.int64), n - 1 + obs_ok.shape[2] + 4
    kernel(
        np.ascontiguousarray(pos, dtype=np.float64),
        np.ascontiguousarray(vel, dtype=np.float64),
        np.ascontiguousarray(u_nom, dtype=np.float64),
        np.ascontiguousarray(gamma, dtype=np.float64),
        float(config.T_c),
        float(config.m),
        float(a),
        float(config.r_s),
        float(config.r_v),
        umax,
        float(rho),
        bool(box),
        np.ascontiguousarray(obs_n),
        np.ascontiguousarray(obs_b),
        np.ascontiguousarray(obs_h),
        np.ascontiguousarray(obs_ok),
        out,
        status,
        n_active,
        n_cons,
        min_h,
        0 if condition == "paper" else 1,
        float(c_v),
        float(c_u),
        float(config.T_c / config.eta),
        float(config.m / config.eta),
        neighbours is not None,
        ptr,
        nbr,
        int(m_rows),
        bool(box_shortcut),
    )
    return out, status, n_active, n_cons, min_h
