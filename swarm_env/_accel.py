"""Optional numba kernel for the core's hot loop over robot pairs.

:func:`pair_summary` computes, in one pass over the pairs and without the (batch, robots, robots)
temporaries of :func:`swarm_env.core.pair_geometry`, the inter-robot term f_F of eq. (4), each
swarm's minimum inter-robot distance and its number of pairs closer than r_s. It is the same
formula as the numpy reference :func:`swarm_env.core.interaction_force` (tests check them against
each other to 1e-12); it exists because the numpy version is memory-bound at large batches and this
loop dominates the sweep. Without numba (or with ``SWARM_ENV_DISABLE_NUMBA=1``) the core uses numpy.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:
    if os.environ.get("SWARM_ENV_DISABLE_NUMBA"):
        raise ImportError
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

__all__ = ["HAVE_NUMBA", "jit_variants", "pair_summary"]


def jit_variants(func):
    """(parallel, serial) numba dispatchers of one loop function, each with its own on-disk cache.

    numba's cache is keyed by the function's qualified name and signature, not by ``parallel``: two
    dispatchers of the same function would load each other's machine code (the parallel one then runs
    serially). Each variant is therefore a copy of the function under its own ``__qualname__``.
    """
    import types

    out = []
    for parallel in (True, False):
        f = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
        f.__qualname__ = f"{func.__qualname__}_{'parallel' if parallel else 'serial'}"
        out.append(numba.njit(parallel=parallel, cache=True)(f))
    return tuple(out)


#: Below this many robots per call the serial kernel runs: numba's thread pool costs more than it
#: saves on small batches, and oversubscribed cores (e.g. pytest-xdist workers) make it far worse.
PARALLEL_MIN_ROBOTS = 4096

if HAVE_NUMBA:

    def _pair_loop(pos, k_F, r_c, r_v, r_s, f_F, min_d, coll):  # pragma: no cover
        B, N = pos.shape[0], pos.shape[1]
        r_v2 = r_v * r_v
        for b in numba.prange(B):
            md = math.inf
            nc = 0
            for i in range(N):
                fx = 0.0
                fy = 0.0
                xi, yi = pos[b, i, 0], pos[b, i, 1]
                for j in range(N):
                    if j == i:
                        continue
                    dx = pos[b, j, 0] - xi
                    dy = pos[b, j, 1] - yi
                    d2 = dx * dx + dy * dy
                    dist = math.sqrt(d2)
                    if j > i:
                        if dist < md:
                            md = dist
                        if dist < r_s:
                            nc += 1
                    if d2 <= r_v2 and dist <= r_v:
                        d = max(dist, 1e-9) / r_c
                        inv = 1.0 / d
                        coef = inv * inv * (inv - 1.0) * math.exp(-d) * (-k_F / r_c)
                        fx += coef * dx
                        fy += coef * dy
                f_F[b, i, 0] = fx
                f_F[b, i, 1] = fy
            min_d[b] = md
            coll[b] = nc

    _pair_kernel_parallel, _pair_kernel_serial = jit_variants(_pair_loop)


def pair_summary(positions: np.ndarray, k_F: float, r_c: float, r_v: float, r_s: float):
    """(f_F (batch, robots, 2), min distance (batch,), collisions (batch,)) with the numba kernel."""
    bsz = positions.shape[0]
    f_F = np.empty(positions.shape)
    min_d = np.empty(bsz)
    coll = np.empty(bsz, dtype=np.int64)
    kernel = _pair_kernel_parallel if positions.shape[0] * positions.shape[1] >= PARALLEL_MIN_ROBOTS else _pair_kernel_serial
    kernel(
        np.ascontiguousarray(positions, dtype=np.float64),
        float(k_F),
        float(r_c),
        float(r_v),
        float(r_s),
        f_F,
        min_d,
        coll,
    )
    return f_F, min_d, coll
