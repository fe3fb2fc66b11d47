"""What the fused CBF kernels share: their parameters, one robot's rows, and one robot's QP.

The rows are those of :func:`swarm_env.cbf.constraints.cbf_rows` (same formulas, same unit
normalisation, same order of box rows): the paper's eq. (12) (:func:`paper_row`) or the
sampled-data condition on the coasting segment (:func:`sampled_row`). :func:`solve_robot` appends
the actuator box and solves with :mod:`swarm_env.kernels.qp`'s scalar solver. The kernels that
loop over robots (:mod:`~swarm_env.kernels.robots`) and over swarms (:mod:`~swarm_env.kernels.paper`)
take these named tuples as arguments and take their arrays out before their parallel loop (see
:mod:`swarm_env.kernels`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from swarm_env.kernels import jit, qp
from swarm_env.kernels.qp import ACTIVE_TOL, FEAS_TOL  # read by numba at compile time

__all__ = ["ROUNDOFF_BAND", "CBFParams", "CBFState", "ObstacleRows", "QPOut", "inlined"]

#: A pair (or obstacle) this close below its safe distance is on the boundary up to round-off: its row
#: keeps the distance instead of asking for it back (see :mod:`swarm_env.cbf.constraints`).
ROUNDOFF_BAND = 1e-6

Array = NDArray[np.float64]


class CBFState(NamedTuple):
    """The robots' state and nominal inputs, each (batch, robots, 2), and gamma per swarm (batch,)."""

    pos: Array
    vel: Array
    u_nom: Array
    gamma: Array


class CBFParams(NamedTuple):
    """The scalars of the rows and the QPs.

    T_c, m, a = eta / m, r_s, r_v of the model; umax (inf without the box), rho (the relaxation's
    weight), box (append the four box rows), shortcut (the paper's condition: first solve without the
    box rows where that gives the same answer, see :func:`solve_robot`); condition 0 (the paper's
    eq. 12) or 1 (sampled-data) with that condition's c_v, c_u (the ZOH coefficients), k_z = T_c / eta
    and tau = m / eta.
    """

    T_c: float
    m: float
    a: float
    r_s: float
    r_v: float
    umax: float
    rho: float
    box: bool
    shortcut: bool
    condition: int
    c_v: float
    c_u: float
    k_z: float
    tau: float


class ObstacleRows(NamedTuple):
    """One row per robot and obstacle, built in numpy (:func:`swarm_env.cbf.constraints.obstacle_rows`):
    normal (batch, robots, obstacles, 2), rhs, h and ok (the row exists) (batch, robots, obstacles)."""

    normal: Array
    rhs: Array
    h: Array
    ok: NDArray[np.bool_]

    @classmethod
    @functools.lru_cache(maxsize=16)
    def none(cls, bsz: int, n: int) -> ObstacleRows:
        """No obstacle (empty arrays, shared: never written)."""
        return cls(np.zeros((bsz, n, 0, 2)), np.zeros((bsz, n, 0)), np.zeros((bsz, n, 0)), np.zeros((bsz, n, 0), dtype=np.bool_))


class QPOut(NamedTuple):
    """The QPs' answers per robot: u (swarms, robots, 2), status, n_active, n_cons, min_h and unsafe
    (a pair or obstacle row with h < -ROUNDOFF_BAND, kept or not) (swarms, robots)."""

    u: Array
    status: NDArray[np.int8]
    n_active: NDArray[np.int64]
    n_cons: NDArray[np.int64]
    min_h: Array
    unsafe: NDArray[np.bool_]

    @classmethod
    def empty(cls, bsz: int, n: int) -> QPOut:
        """Uninitialised outputs of ``bsz`` swarms of ``n`` robots."""
        counts = (np.empty((bsz, n), dtype=np.int64), np.empty((bsz, n), dtype=np.int64))
        flags = np.empty((bsz, n), dtype=np.bool_)
        return cls(np.empty((bsz, n, 2)), np.empty((bsz, n), dtype=np.int8), *counts, np.empty((bsz, n)), flags)


def paper_row(dx, dy, d2, qx, qy, g, prm):  # pragma: no cover - compiled by numba
    """The paper's row (eq. 12) of robot i for neighbour j, from x_ij = (dx, dy), d2 = |x_ij|^2,
    v_ij = (qx, qy) and gamma ``g``: (n_x, n_y, right-hand side, h)."""
    T_c = prm.T_c
    rr = max(math.sqrt(d2), 1e-12)
    nx = dx / rr
    ny = dy / rr
    s = qx * nx + qy * ny
    h = rr + s * T_c - prm.r_s
    lfh = s + (T_c / rr) * (qx * qx + qy * qy - s * s) - prm.a * T_c * s
    rhs = (prm.m / (2.0 * T_c)) * (lfh + g * h)
    return nx, ny, rhs, h


def tighten(rhs):  # pragma: no cover - compiled by numba
    """A sampled row's right-hand side lowered by the solver's feasibility tolerance: the solvers accept
    a . u <= b + FEAS_TOL (1 + |b|), so their answer satisfies the untightened row up to FEAS_TOL^2,
    and a distance kept by rows that only ask to keep it cannot leak away step after step. u = 0 still
    passes the solvers' test of a row whose untightened right-hand side is >= 0."""
    return rhs - FEAS_TOL * (1.0 + abs(rhs))


def zero_passes(rhs):  # pragma: no cover - compiled by numba
    """Does u = 0 satisfy a row with this right-hand side, by the solvers' own test?"""
    return rhs >= -FEAS_TOL * (1.0 + abs(rhs))


def sampled_row(dx, dy, d2, qx, qy, lam, limit, order, prm):  # pragma: no cover - compiled by numba
    """The sampled-data row of robot i for neighbour j on the coasting segment [x_ij, z_ij], with
    lam = min(gamma T_c, 1) and ``order`` +1 if j > i else -1 (the direction of a degenerate pair):
    (keep, n_x, n_y, right-hand side, h). A row is not kept if it cannot bind inside the actuator box,
    or if its right-hand side reaches ``limit`` (slack, see the robot loop); h is returned either way
    (0 for a pair skipped by the lower bound, which is safe)."""
    r_s = prm.r_s
    zx = prm.tau * qx
    zy = prm.tau * qy
    dd = zx * zx + zy * zy
    if limit < math.inf:  # lower bound of rhs: lam (||c|| - r_s) / (2 k_z), ||c|| >= ||p|| - ||zeta - p||
        lb = lam * (math.sqrt(d2) - math.sqrt(dd) - r_s) / (2.0 * prm.k_z)
        if lb >= limit:
            return False, 0.0, 0.0, 0.0, 0.0
    t = 0.0
    if dd > 0.0:
        t = min(max(-(dx * zx + dy * zy) / dd, 0.0), 1.0)
    cx = dx + t * zx
    cy = dy + t * zy
    nc = math.sqrt(cx * cx + cy * cy)
    h = nc - r_s
    if h >= -ROUNDOFF_BAND:
        nx, ny = fallback_normal(cx, cy, nc, dx, dy, d2, order)
        R = r_s + (1.0 - lam) * (nc - r_s)
        if R > nc:
            R = nc  # at the boundary up to round-off: keep the distance (u = 0 stays feasible)
        # n . y - ||c|| >= 0 for every point y of the segment: clamp its rounding at 0
        ex = max(nx * (dx + prm.c_v * qx) + ny * (dy + prm.c_v * qy) - nc, 0.0)
        ez = max(nx * (dx + zx) + ny * (dy + zy) - nc, 0.0)
        rhs = tighten(min((ex + (nc - R)) / (2.0 * prm.c_u), (ez + (nc - R)) / (2.0 * prm.k_z)))
    else:  # outside the safe set: along the pair's line, back to r_s within this period or the box's most
        nx, ny = fallback_normal(0.0, 0.0, 0.0, dx, dy, d2, order)
        ax = nx * (dx + prm.c_v * qx) + ny * (dy + prm.c_v * qy)
        az = nx * (dx + zx) + ny * (dy + zy)
        rhs = max(tighten(min((ax - r_s) / (2.0 * prm.c_u), (az - r_s) / (2.0 * prm.k_z))), -prm.umax / max(abs(nx), abs(ny)))
    reach = prm.umax * (abs(nx) + abs(ny))
    if rhs >= reach or rhs >= limit:
        return False, nx, ny, rhs, h  # cannot bind inside the actuator box, or slack
    return True, nx, ny, rhs, h


def fallback_normal(cx, cy, nc, dx, dy, d2, order):  # pragma: no cover - compiled by numba
    """The unit normal c / ||c|| of a pair's row; where c (the segment's point nearest to the origin)
    is degenerate, the pair's line x_ij, and where the robots coincide too, +-x by index order. Both
    fallbacks are antisymmetric (robot j's normal is robot i's negated), so they push the pair apart."""
    if nc > 1e-12:
        return cx / nc, cy / nc
    dn = math.sqrt(d2)
    if dn > 1e-12:
        return dx / dn, dy / dn
    return order, 0.0


def _check_rows(A, bb, valid, k, un0, un1, condition):  # pragma: no cover - compiled by numba
    """Does u_nom satisfy the first k rows (the solvers' own tests), and how many are active there."""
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
    return feasible, cnt


def _solve_inside_box(A, bb, valid, soft, thr, k, prm, un0, un1):  # pragma: no cover - compiled by numba
    """:func:`solve_robot`'s shortcut: the QP without the box rows, if its answer is provably the full
    QP's. Returns (done, u0, u1, status, n_active)."""
    margin = 1e-6 * (1.0 + prm.umax)  # >> the solvers' tolerances on a box row, 1e-7 (1 + u_max)
    gap = prm.umax - max(abs(un0), abs(un1))
    if gap <= 2.0 * margin:
        return False, 0.0, 0.0, 0, 0
    feasible, cnt = _check_rows(A, bb, valid, k, un0, un1, 0)
    if feasible:
        return True, un0, un1, 0, cnt
    u0, u1, st = qp._solve_violated(A, bb, valid, soft, k, un0, un1, prm.umax, prm.rho, thr)
    lim = gap - margin
    # status 1 and not the u = 0 backup (taken when no candidate is feasible: with the box, a box
    # vertex could be); inside the box; cheaper than any point on its edges
    done = (
        st == 1
        and not (u0 == 0.0 and u1 == 0.0)
        and max(abs(u0), abs(u1)) < prm.umax - margin
        and (u0 - un0) ** 2 + (u1 - un1) ** 2 < lim * lim * (1.0 - 1e-9)
    )
    if not done:
        return False, 0.0, 0.0, 0, 0
    return True, u0, u1, st, qp._count_active(A[:k], bb[:k], valid[:k], u0, u1)


def solve_robot(A, bb, valid, soft, hrow, thr, k, prm, un0, un1):  # pragma: no cover - compiled by numba
    """One robot's QP from its k CBF rows in the scratch buffer (the box rows appended, soft = False):
    returns (u0, u1, status, n_active, n_constraints, min_h).

    A robot whose nominal input already satisfies every row (most of them) is found, and its active
    rows counted, in one pass over the rows, with the solvers' own tests: the same status, input and
    count as the solver's first check followed by its count of active rows.

    ``prm.shortcut`` (the paper's condition, whose solver enumerates candidates): when the nominal
    input is inside the actuator box by more than a margin, the QP is first solved without the four
    box rows. Its answer is kept if it is a candidate strictly inside the box, closer to the nominal
    input than the box's nearest edge: then it is also the enumeration's answer with the box rows,
    bit for bit. The box rows only add candidates on the box edges, which are farther (their computed
    coordinate is +-u_max to two roundings, far inside the margin), and only remove candidates outside
    the box; the others keep their order and their computed values. Otherwise (a rare, large input)
    the full QP is solved. The box rows are counted in n_constraints either way.
    """
    mh = math.inf
    for e in range(k):
        if hrow[e] < mh:
            mh = hrow[e]
    if prm.shortcut and prm.box and prm.condition == 0:
        done, u0, u1, st, cnt = _solve_inside_box(A, bb, valid, soft, thr, k, prm, un0, un1)
        if done:
            return u0, u1, st, cnt, k + 4, mh
    if prm.box:
        for e in range(4):
            A[k, 0] = 1.0 if e == 0 else (-1.0 if e == 1 else 0.0)
            A[k, 1] = 1.0 if e == 2 else (-1.0 if e == 3 else 0.0)
            bb[k] = prm.umax
            valid[k] = True
            soft[k] = False  # the box is hard (the scratch buffer is reused across robots)
            k += 1
    feasible, cnt = _check_rows(A, bb, valid, k, un0, un1, prm.condition)
    if feasible:
        return un0, un1, 0, cnt, k, mh
    if prm.condition == 0:  # the paper's condition keeps the enumeration
        u0, u1, st = qp._solve_violated(A, bb, valid, soft, k, un0, un1, prm.umax, prm.rho, thr)
    else:
        u0, u1, st = qp._solve_one_dual(A[:k], bb[:k], valid[:k], soft[:k], un0, un1, prm.umax, prm.rho)
    return u0, u1, st, qp._count_active(A[:k], bb[:k], valid[:k], u0, u1), k, mh


#: The helpers :func:`inlined` compiles, callers after callees.
_HELPERS = (
    "paper_row",
    "tighten",
    "zero_passes",
    "fallback_normal",
    "sampled_row",
    "_check_rows",
    "_solve_inside_box",
    "solve_robot",
)


@functools.cache
def inlined() -> None:
    """Compile qp's scalar solver, then replace this module's helpers (in its globals, where numba
    looks them up) by builds to be inlined into the kernels that call them."""
    qp.compiled()
    g = globals()
    for name in _HELPERS:
        g[name] = jit.inline(g[name])
