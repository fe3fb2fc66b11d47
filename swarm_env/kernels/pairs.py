"""The base model's pair term, eq. (4), and the loops that sum it over a swarm's robot pairs.

One pair's part is written once, in :func:`pair_force` (is the pair within r_v, and the coefficient
c of x_ij in robot i's term c x_ij) and :func:`pair_step` (that pair's contribution to the running
minimum distance, the collision count and robot i's force). The dense loop here, the sparse loops
over a neighbour list and the fused step of the paper's condition (:mod:`swarm_env.kernels.paper`)
all call them. Their numpy counterparts are :func:`swarm_env.base_model.interaction_force` and the
numpy branch of :func:`swarm_env._accel.pair_summary_sparse` (equal to round-off).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from swarm_env.kernels import jit

__all__ = ["PairParams", "PairSummary", "dense_kernels", "inlined", "pair_force", "pair_params", "pair_step", "sparse_kernels"]

prange = range  # numba.prange once compiled (numba reads module globals when it compiles)


class PairSummary(NamedTuple):
    """What one pass over a batch's robot pairs gives: the base model's f_F (batch, robots, 2), each
    swarm's minimum inter-robot distance (batch,) and its number of pairs closer than the collision
    distance (batch,)."""

    f_F: NDArray[np.float64]
    min_distance: NDArray[np.float64]
    collisions: NDArray[np.int64]


class PairParams(NamedTuple):
    """The constants of one pass over the pairs: r_v and r_v^2 (eq. 4's range), t2 = max(r_v, r_coll)^2
    (beyond it a pair needs no square root), r_coll (the collision distance), r_c and kc = -k_F / r_c."""

    r_v: float
    r_v2: float
    t2: float
    r_coll: float
    r_c: float
    kc: float


def pair_params(k_F: float, r_c: float, r_v: float, r_coll: float) -> PairParams:
    """:class:`PairParams` of the base model's gains and radii (in Python or inside a kernel)."""
    r_v2 = r_v * r_v
    return PairParams(r_v, r_v2, max(r_v2, r_coll * r_coll), r_coll, r_c, -k_F / r_c)


def pair_force(d2, dist, pp):  # pragma: no cover - compiled by numba
    """Eq. (4) for one pair at distance ``dist`` (``d2`` its square before the root): (whether the pair
    is within r_v, c) with robot i's term c x_ij. Coincident robots get a finite coefficient (times
    x_ij = 0)."""
    if d2 <= pp.r_v2 and dist <= pp.r_v:
        d = max(dist, 1e-9) / pp.r_c
        inv = 1.0 / d
        return True, inv * inv * (inv - 1.0) * math.exp(-d) * pp.kc
    return False, 0.0


def pair_step(dx, dy, d2, pp, md2, nc, fx, fy):  # pragma: no cover - compiled by numba
    """One pair (i < j) of a swarm's pair loop, x_ij = (dx, dy), d2 = |x_ij|^2: the running minimum
    of d^2, the collision count and robot i's force (fx, fy) updated; returns them with
    (whether the pair exerts a force, its term (cx, cy) on robot i). The caller subtracts that term
    from robot j's force: -(c x_ij) is exactly the term robot j computes from x_ji = -x_ij. (The
    callers keep that write in their own loop: numba's serial build of the loop ran much slower
    with array writes inside this inlined function.)

    The square root is taken only within t2 (sqrt is monotone and exact on r^2: no other pair can
    count or exert a force)."""
    if d2 < md2:
        md2 = d2
    if d2 > pp.t2:
        return md2, nc, fx, fy, False, 0.0, 0.0
    dist = math.sqrt(d2)
    if dist < pp.r_coll:
        nc += 1
    force, coef = _pair_force(d2, dist, pp)
    if force:
        cx = coef * dx
        cy = coef * dy
        return md2, nc, fx + cx, fy + cy, True, cx, cy
    return md2, nc, fx, fy, False, 0.0, 0.0


_pair_force: Any = None  # the inlined numba builds of the functions above, bound by inlined()
_pair_step: Any = None
_pair_params: Any = None


@functools.cache
def inlined() -> dict[str, Any]:
    """:func:`pair_params`, :func:`pair_force` and :func:`pair_step` compiled to be inlined into the
    kernels that call them (bound into this module's globals, where numba looks them up)."""
    g = globals()
    jit.bind_prange(g)
    for name in ("pair_params", "pair_force", "pair_step"):
        g[f"_{name}"] = jit.inline(g[name])
    return {name: g[f"_{name}"] for name in ("pair_params", "pair_force", "pair_step")}


# ---------------------------------------------------------------------------------------------- dense
def _pair_loop(pos, k_F, r_c, r_v, r_coll, f_F, min_d, coll):  # pragma: no cover - compiled by numba
    """Each pair (i < j) of every swarm once (:func:`pair_step`): its term added to robot i, subtracted from robot j.

    Bit-identical to summing, for every robot i, the terms of j = 0..N-1 in index order: robot k
    receives the terms of i < k while the outer loop passes i (in index order), then those of j > k.
    The minimum distance is the square root of the minimum d^2 (the same number). The scalars stay
    separate arguments: a call from Python with a tuple argument costs about a microsecond more,
    which shows in the core's step at batch 1.
    """
    B, N = pos.shape[0], pos.shape[1]
    pp = _pair_params(k_F, r_c, r_v, r_coll)
    for b in prange(B):
        md2 = math.inf
        nc = 0
        for i in range(N):
            f_F[b, i, 0] = 0.0
            f_F[b, i, 1] = 0.0
        for i in range(N):
            xi, yi = pos[b, i, 0], pos[b, i, 1]
            fx = f_F[b, i, 0]
            fy = f_F[b, i, 1]
            for j in range(i + 1, N):
                dx = pos[b, j, 0] - xi
                dy = pos[b, j, 1] - yi
                md2, nc, fx, fy, force, cx, cy = _pair_step(dx, dy, dx * dx + dy * dy, pp, md2, nc, fx, fy)
                if force:
                    f_F[b, j, 0] -= cx
                    f_F[b, j, 1] -= cy
            f_F[b, i, 0] = fx
            f_F[b, i, 1] = fy
        min_d[b] = math.sqrt(md2)
        coll[b] = nc


@functools.cache
def dense_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the dense pair loop."""
    inlined()
    return jit.jit_variants(_pair_loop)


# ---------------------------------------------------------------------------------------------- sparse
def _pair_coef_loop(pos, pb, pi, pj, pp, coef, inr, dist):  # pragma: no cover - compiled by numba
    """Once per listed pair (i < j): its distance and eq. (4)'s coefficient (:func:`pair_force`)."""
    for p in prange(pb.shape[0]):
        b, i, j = pb[p], pi[p], pj[p]
        dx = pos[b, j, 0] - pos[b, i, 0]
        dy = pos[b, j, 1] - pos[b, i, 1]
        d2 = dx * dx + dy * dy
        dd = math.sqrt(d2)
        dist[p] = dd
        inr[p], coef[p] = _pair_force(d2, dd, pp)


def _pair_force_loop(pos, ptr, nbr, pid, coef, inr, f_F):  # pragma: no cover - compiled by numba
    """Per robot (in parallel, also within one swarm): f_F summed over its neighbours in index order."""
    B, N = pos.shape[0], pos.shape[1]
    for r in prange(B * N):
        b = r // N
        i = r - b * N
        fx = 0.0
        fy = 0.0
        xi, yi = pos[b, i, 0], pos[b, i, 1]
        for e in range(ptr[r], ptr[r + 1]):
            p = pid[e]
            if inr[p]:
                j = nbr[e]
                c = coef[p]
                fx += c * (pos[b, j, 0] - xi)
                fy += c * (pos[b, j, 1] - yi)
        f_F[b, i, 0] = fx
        f_F[b, i, 1] = fy


def _pair_min_loop(dist, swarm_ptr, r_coll, min_d, coll):  # pragma: no cover - compiled by numba
    """Per swarm: the minimum listed distance and the number of listed pairs closer than r_coll."""
    for b in prange(swarm_ptr.shape[0] - 1):
        md = math.inf
        nc = 0
        for p in range(swarm_ptr[b], swarm_ptr[b + 1]):
            d = dist[p]
            if d < md:
                md = d
            if d < r_coll:
                nc += 1
        min_d[b] = md
        coll[b] = nc


@functools.cache
def sparse_kernels() -> dict[str, tuple[Any, Any]]:
    """(parallel, serial) builds of the three sparse loops, by name (``coef``, ``force``, ``min``)."""
    inlined()
    return {
        "coef": jit.jit_variants(_pair_coef_loop),
        "force": jit.jit_variants(_pair_force_loop),
        "min": jit.jit_variants(_pair_min_loop),
    }
