"""Optional numba kernels for the core's hot loop over robot pairs, compiled on first use.

:func:`pair_summary` computes, in one pass over the pairs and without the (batch, robots, robots)
temporaries of :func:`swarm_env.core.pair_geometry`, the inter-robot term f_F of eq. (4), each
swarm's minimum inter-robot distance and its number of pairs closer than r_s. It is the same
formula as the numpy reference :func:`swarm_env.base_model.interaction_force` (tests check them
against each other to 1e-12); it exists because the numpy version is memory-bound at large batches
and this loop dominates the sweep. Without numba (or with ``SWARM_ENV_DISABLE_NUMBA=1``) the core
uses numpy.

numba is *not* imported with the package: :data:`HAVE_NUMBA` only checks that it is installed, and
the kernels are built the first time they run (about 1-2 s to import numba and load the cached
machine code, longer on the very first run while numba compiles and fills its on-disk cache).
"""

from __future__ import annotations

import functools
import importlib.util
import math
import os
import types
from collections.abc import Callable
from typing import Any

import numpy as np

#: numba is installed and not refused by ``SWARM_ENV_DISABLE_NUMBA`` (checked without importing it).
HAVE_NUMBA = not os.environ.get("SWARM_ENV_DISABLE_NUMBA") and importlib.util.find_spec("numba") is not None

__all__ = ["HAVE_NUMBA", "PARALLEL_MIN_ROBOTS", "jit_variants", "pair_summary", "pair_summary_sparse"]

#: Below this many robots per call the serial kernel runs: numba's thread pool costs more than it
#: saves on small batches, and oversubscribed cores (e.g. pytest-xdist workers) make it far worse.
PARALLEL_MIN_ROBOTS = 4096


def jit_variants(func: Callable[..., Any]) -> tuple[Any, Any]:
    """(parallel, serial) numba dispatchers of one loop function, each with its own on-disk cache.

    numba's cache is keyed by the function's qualified name and signature, not by ``parallel``: two
    dispatchers of the same function would load each other's machine code (the parallel one then runs
    serially). Each variant is therefore a copy of the function under its own ``__qualname__``.
    """
    import numba

    out = []
    for parallel in (True, False):
        f = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
        f.__qualname__ = f"{func.__qualname__}_{'parallel' if parallel else 'serial'}"
        out.append(numba.njit(parallel=parallel, cache=True)(f))
    return out[0], out[1]


#: ``range`` until numba is loaded, then ``numba.prange`` (numba reads module globals when it compiles).
prange = range


def load_numba() -> Any:
    """Import numba and point this module's ``prange`` at ``numba.prange``; returns the module."""
    import numba

    globals()["prange"] = numba.prange
    return numba


def _f_F_coef_py(dist, r_c, kc):  # pragma: no cover - compiled by numba
    """Eq. (4)'s coefficient of x_ij for a pair at distance ``dist`` (kc = -k_F / r_c): robot i's term is
    coef x_ij. Coincident robots get a finite coefficient (times x_ij = 0). Inlined where f_F is summed."""
    d = max(dist, 1e-9) / r_c
    inv = 1.0 / d
    return inv * inv * (inv - 1.0) * math.exp(-d) * kc


def _pair_terms_py(dx, dy, d2, t2, r_v2, r_v, r_s, r_c, kc):  # pragma: no cover - compiled by numba
    """One pair's part of the pair summary from x_ij = (dx, dy), d2 = |x_ij|^2:
    (1 if it collides (|x_ij| < r_s) else 0, whether it exerts eq. (4)'s force, the force's term on
    robot i). The square root is taken only within t2 = max(r_v, r_s)^2 (sqrt is monotone and exact
    on r^2: no other pair can count). Shared, inlined, by every kernel that sums f_F over all pairs.
    The callers add the term to the two robots themselves: with those writes to f_F inside the inlined
    function, numba's serial build of the pair loop ran 2.4x slower (its parallel build did not)."""
    if d2 > t2:
        return 0, False, 0.0, 0.0
    dist = math.sqrt(d2)
    hit = 1 if dist < r_s else 0
    if d2 <= r_v2 and dist <= r_v:
        coef = _f_F_coef(dist, r_c, kc)
        return hit, True, coef * dx, coef * dy
    return hit, False, 0.0, 0.0


_f_F_coef: Any = None  # the numba dispatchers of _f_F_coef_py and _pair_terms_py, bound by pair_terms()
_pair_terms: Any = None


@functools.cache
def pair_terms() -> Any:
    """:func:`_pair_terms_py` (and the :func:`_f_F_coef_py` it calls) compiled to be inlined into the
    kernels that call them; returns the first."""
    numba = load_numba()
    g = globals()
    g["_f_F_coef"] = numba.njit(cache=True, inline="always")(_f_F_coef_py)
    g["_pair_terms"] = numba.njit(cache=True, inline="always")(_pair_terms_py)
    return g["_pair_terms"]


def _pair_loop(pos, k_F, r_c, r_v, r_s, f_F, min_d, coll):  # pragma: no cover - compiled by numba
    """Each pair (i < j) once: its f_F term is added to robot i and subtracted from robot j.

    Bit-identical to summing, for every robot i, the terms of j = 0..N-1 in index order: robot k
    receives the terms of i < k while the outer loop passes i (in index order), then those of j > k,
    and -(c dx) is exactly the term robot j computes from x_ji = -x_ij. The minimum distance is the
    square root of the minimum d^2 (the same number). The fused CBF kernel of the paper's condition
    (:func:`swarm_env.cbf.fused._paper_swarm_loop`) runs this same loop inside its own.
    """
    B, N = pos.shape[0], pos.shape[1]
    r_v2 = r_v * r_v
    t2 = max(r_v2, r_s * r_s)
    kc = -k_F / r_c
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
                d2 = dx * dx + dy * dy
                if d2 < md2:
                    md2 = d2
                hit, force, cx, cy = _pair_terms(dx, dy, d2, t2, r_v2, r_v, r_s, r_c, kc)
                nc += hit
                if force:
                    fx += cx
                    fy += cy
                    f_F[b, j, 0] -= cx
                    f_F[b, j, 1] -= cy
            f_F[b, i, 0] = fx
            f_F[b, i, 1] = fy
        min_d[b] = math.sqrt(md2)
        coll[b] = nc


@functools.cache
def _pair_kernels() -> tuple[Any, Any]:
    load_numba()
    pair_terms()
    return jit_variants(_pair_loop)


def pair_summary(positions: np.ndarray, k_F: float, r_c: float, r_v: float, r_s: float):
    """(f_F (batch, robots, 2), min distance (batch,), collisions (batch,)) with the numba kernel."""
    if not HAVE_NUMBA:
        raise RuntimeError("pair_summary needs numba: pip install 'swarm-env[fast]'")
    bsz = positions.shape[0]
    f_F = np.empty(positions.shape)
    min_d = np.empty(bsz)
    coll = np.empty(bsz, dtype=np.int64)
    parallel, serial = _pair_kernels()
    kernel = parallel if positions.shape[0] * positions.shape[1] >= PARALLEL_MIN_ROBOTS else serial
    kernel(np.ascontiguousarray(positions, dtype=np.float64), float(k_F), float(r_c), float(r_v), float(r_s), f_F, min_d, coll)
    return f_F, min_d, coll


# ---------------------------------------------------------------------------------------------- sparse
def _pair_coef_loop(pos, pb, pi, pj, k_F, r_c, r_v, coef, inr, dist):  # pragma: no cover - compiled by numba
    """Once per pair (i < j): its distance and f_F coefficient (:func:`_f_F_coef_py`, as in :func:`_pair_loop`)."""
    r_v2 = r_v * r_v
    for p in prange(pb.shape[0]):
        b, i, j = pb[p], pi[p], pj[p]
        dx = pos[b, j, 0] - pos[b, i, 0]
        dy = pos[b, j, 1] - pos[b, i, 1]
        d2 = dx * dx + dy * dy
        dd = math.sqrt(d2)
        dist[p] = dd
        inr[p] = d2 <= r_v2 and dd <= r_v
        if inr[p]:
            coef[p] = _f_F_coef(dd, r_c, -k_F / r_c)
        else:
            coef[p] = 0.0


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


def _pair_min_loop(dist, swarm_ptr, r_s, min_d, coll):  # pragma: no cover - compiled by numba
    for b in prange(swarm_ptr.shape[0] - 1):
        md = math.inf
        nc = 0
        for p in range(swarm_ptr[b], swarm_ptr[b + 1]):
            d = dist[p]
            if d < md:
                md = d
            if d < r_s:
                nc += 1
        min_d[b] = md
        coll[b] = nc


@functools.cache
def _sparse_kernels() -> dict[str, tuple[Any, Any]]:
    load_numba()
    pair_terms()
    return {f.__name__: jit_variants(f) for f in (_pair_coef_loop, _pair_force_loop, _pair_min_loop)}


def pair_summary_sparse(positions: np.ndarray, nb: Any, k_F: float, r_c: float, r_v: float, r_s: float, numba: bool = HAVE_NUMBA):
    """:func:`pair_summary` over a :class:`~swarm_env.neighbours.NeighbourPairs` list (radius >= r_v):
    each pair's coefficient once, the forces per robot in parallel (also within one swarm). Bit-identical
    to the dense kernel. Without numba the same sums run in numpy (equal to round-off)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    bsz, n, _ = pos.shape
    n_pairs = len(nb.pair_b)
    coef, dist = np.empty(n_pairs), np.empty(n_pairs)
    inr = np.empty(n_pairs, dtype=np.bool_)
    f_F = np.empty(pos.shape)
    min_d = np.empty(bsz)
    coll = np.empty(bsz, dtype=np.int64)
    if numba and HAVE_NUMBA:
        k = _sparse_kernels()
        par = bsz * n >= PARALLEL_MIN_ROBOTS
        pick = {name: variants[0] if par else variants[1] for name, variants in k.items()}
        pick["_pair_coef_loop"](pos, nb.pair_b, nb.pair_i, nb.pair_j, float(k_F), float(r_c), float(r_v), coef, inr, dist)
        pick["_pair_force_loop"](pos, nb.ptr, nb.nbr, nb.pid, coef, inr, f_F)
        pick["_pair_min_loop"](dist, nb.swarm_ptr, float(r_s), min_d, coll)
    else:  # numpy: the same terms, summed by bincount (order differs: equal to round-off, not bitwise)
        d = pos[nb.pair_b, nb.pair_j] - pos[nb.pair_b, nb.pair_i]
        dist[:] = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        inr[:] = dist <= r_v
        dn = np.maximum(dist, 1e-9) / r_c
        coef[:] = np.where(inr, (1.0 / dn) ** 2 * (1.0 / dn - 1.0) * np.exp(-dn) * (-k_F / r_c), 0.0)
        gi, gj = nb.pair_b * n + nb.pair_i, nb.pair_b * n + nb.pair_j
        for ax in range(2):
            w = coef * d[:, ax]
            f_F[..., ax] = (np.bincount(gi, w, bsz * n) - np.bincount(gj, w, bsz * n)).reshape(bsz, n)
        seg = np.repeat(np.arange(bsz), np.diff(nb.swarm_ptr))
        min_d[:] = np.inf
        np.minimum.at(min_d, seg, dist)
        coll[:] = np.bincount(seg, dist < r_s, bsz).astype(np.int64)
    # no pair within the radius: the nearest pair is farther, and the list cannot see it
    far = ~(min_d <= nb.radius)
    for b in np.flatnonzero(far):
        min_d[b] = _nearest_pair_distance(pos[b])
    return f_F, min_d, coll


def _nearest_pair_distance(pos: np.ndarray) -> float:
    """The smallest distance between two robots of one swarm (k-d tree nearest neighbours)."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(pos).query(pos, k=2)
    d = pos[idx[:, 1]] - pos
    return float(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).min())


def _extent_loop(pos, out):  # pragma: no cover - compiled by numba
    for b in prange(pos.shape[0]):
        lo0 = hi0 = pos[b, 0, 0]
        lo1 = hi1 = pos[b, 0, 1]
        for i in range(1, pos.shape[1]):
            x, y = pos[b, i, 0], pos[b, i, 1]
            lo0, hi0 = min(lo0, x), max(hi0, x)
            lo1, hi1 = min(lo1, y), max(hi1, y)
        out[b, 0] = hi0 - lo0
        out[b, 1] = hi1 - lo1


@functools.cache
def _extent_kernels() -> tuple[Any, Any]:
    load_numba()
    return jit_variants(_extent_loop)


def extents(positions: np.ndarray) -> np.ndarray:
    """(l_x, l_y) of every swarm, (batch, 2): max minus min coordinate. numpy's reductions over the
    robot axis of a (batch, robots, 2) array are strided and cost ~30x more than this loop (a sweep
    records them every step); both give the same numbers (max and min are exact)."""
    if not HAVE_NUMBA:
        return positions.max(axis=1) - positions.min(axis=1)  # type: ignore[no-any-return]
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    out = np.empty((pos.shape[0], 2))
    parallel, serial = _extent_kernels()
    (parallel if pos.shape[0] * pos.shape[1] >= PARALLEL_MIN_ROBOTS else serial)(pos, out)
    return out


# ---------------------------------------------------------------------------------------------- step
def _zoh_loop(pos, vel, u, umax, alpha, c_v, c_u, c_w, new_pos, new_vel, u_out):  # pragma: no cover - numba
    """Clip to the box and take the exact ZOH step in one pass; returns the number of non-finite inputs
    (the caller refuses the step then). The same operations, in the same order, as
    :func:`swarm_env.core.zoh_step` after ``np.clip``: the same bits."""
    B, N = pos.shape[0], pos.shape[1]
    bad = 0
    for b in prange(B):
        for i in range(N):
            for ax in range(2):
                w = u[b, i, ax]
                if not math.isfinite(w):
                    bad += 1
                w = min(max(w, -umax), umax)
                v = vel[b, i, ax]
                u_out[b, i, ax] = w
                new_pos[b, i, ax] = pos[b, i, ax] + c_v * v + c_u * w
                new_vel[b, i, ax] = alpha * v + c_w * w
    return bad


@functools.cache
def _zoh_kernels() -> tuple[Any, Any]:
    load_numba()
    return jit_variants(_zoh_loop)


def zoh_step_clipped(
    pos: np.ndarray, vel: np.ndarray, u: np.ndarray, umax: float, coefficients: tuple[float, float, float, float]
):
    """(new positions, new velocities, clipped u) with the numba kernel, or None if ``u`` is not finite."""
    alpha, c_v, c_u, c_w = coefficients
    new_pos, new_vel, u_out = np.empty(pos.shape), np.empty(pos.shape), np.empty(pos.shape)
    parallel, serial = _zoh_kernels()
    kernel = parallel if pos.shape[0] * pos.shape[1] >= PARALLEL_MIN_ROBOTS else serial
    c = np.ascontiguousarray
    bad = kernel(c(pos), c(vel), c(u, dtype=np.float64), float(umax), alpha, c_v, c_u, c_w, new_pos, new_vel, u_out)
    return None if bad else (new_pos, new_vel, u_out)


# ---------------------------------------------------------------------------------------------- field
def _periodic_dir_loop(pos, axis, amplitude, wavelength, period, phase, t, out):  # pragma: no cover - numba
    """Unit gradient of the periodic field: g = (-A k) sin(k x) sin(2 pi t / T_f + phase) on ``axis``
    with k = 2 pi / lambda, g / sqrt(g g) where sqrt(g g) > 1e-300, else 0 (the operations of
    :meth:`swarm_env.fields.PeriodicField.unit_gradient`, in its order). A parameter holds one value
    per swarm or one for all (index b % its length).

    Most robots skip the sine of their position. In binary floating point sqrt(fl(g g)) = |g| when
    g g neither underflows nor overflows, so the answer is g / |g| = +-1 exactly: the sign of g. The
    sign of sin(y), y = k x, is (-1)^q sign(r) with q = round(y / pi) and r = y - q pi, |r| <= pi / 2;
    r computed in floating point is off by less than 1e-15 (1 + |y|), so where |r| > 1e-9 (1 + |y|)
    that sign is certain, and libm's sine (error < 1 ulp) has it too, being at least 6e-10 in size.
    The per-swarm bound on |A k tf| keeps g g normal there. Every other robot (near a zero of the
    field, or |y| >= 1e6, or a swarm whose bound fails) takes the sine: the same bits either way
    (tested against the numpy path). Taking the sine was 80 % of this kernel's time."""
    B, N = pos.shape[0], pos.shape[1]
    other = 1 - axis
    inv_pi = 1.0 / math.pi
    for b in prange(B):
        k = 2.0 * math.pi / wavelength[b % wavelength.shape[0]]
        minus_a_k = -amplitude[b % amplitude.shape[0]] * k
        tf = math.sin(2.0 * math.pi * t[b] / period[b % period.shape[0]] + phase[b % phase.shape[0]])
        scale = abs(minus_a_k) * abs(tf)
        # with |sin| in [6e-10, 1]: |g| in [6e-140, 1e130], so g g is a normal number
        sure = 1e-130 < scale < 1e130
        s0 = 1.0 if (minus_a_k > 0.0) == (tf > 0.0) else -1.0
        for i in range(N):
            out[b, i, other] = 0.0
            y = k * pos[b, i, axis]
            if sure and abs(y) < 1e6:
                q = math.floor(y * inv_pi + 0.5)
                r = y - q * math.pi
                if abs(r) > 1e-9 * (1.0 + abs(y)):
                    odd = q - 2.0 * math.floor(0.5 * q) != 0.0
                    out[b, i, axis] = s0 if (r > 0.0) != odd else -s0
                    continue
            g = minus_a_k * math.sin(y) * tf
            norm = math.sqrt(g * g)
            out[b, i, axis] = g / norm if norm > 1e-300 else 0.0


@functools.cache
def _dir_kernels() -> tuple[Any, Any]:
    load_numba()
    return jit_variants(_periodic_dir_loop)


def periodic_direction(
    pos: np.ndarray,
    axis: int,
    amplitude: np.ndarray,
    wavelength: np.ndarray,
    period: np.ndarray,
    phase: np.ndarray,
    t: np.ndarray,
) -> np.ndarray:
    """The periodic field's unit gradient, (batch, robots, 2), in one pass: the parameters are 1-D arrays
    of length 1 or batch (the caller checks), ``t`` (batch,)."""
    out = np.empty(pos.shape)
    parallel, serial = _dir_kernels()
    kernel = parallel if pos.shape[0] * pos.shape[1] >= PARALLEL_MIN_ROBOTS else serial
    kernel(pos, int(axis), amplitude, wavelength, period, phase, t, out)
    return out
