"""The core's entry points to its numba kernels (:mod:`swarm_env.kernels`), compiled on first use.

:func:`pair_summary` computes, in one pass over the pairs and without the (batch, robots, robots)
temporaries of :func:`swarm_env.core.pair_geometry`, the inter-robot term f_F of eq. (4), each
swarm's minimum inter-robot distance and its number of pairs closer than r_s. It is the same
formula as the numpy reference :func:`swarm_env.base_model.interaction_force` (tests check them
against each other to 1e-12); it exists because the numpy version is memory-bound at large batches
and this loop dominates the sweep. Without numba (or with ``SWARM_ENV_DISABLE_NUMBA=1``) the core
uses numpy.

numba is *not* imported with the package: :data:`HAVE_NUMBA` only checks that it is installed, and
the kernels are built the first time they run (numba loads them from its on-disk cache, or compiles
them on the very first run).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm_env.kernels import pairs, state
from swarm_env.kernels.jit import HAVE_NUMBA, PARALLEL_MIN_ROBOTS, pick
from swarm_env.kernels.pairs import PairSummary, pair_params

__all__ = [
    "HAVE_NUMBA",
    "PARALLEL_MIN_ROBOTS",
    "PairSummary",
    "extents",
    "pair_summary",
    "pair_summary_sparse",
    "periodic_direction",
    "zoh_step_clipped",
]


def pair_summary(positions: np.ndarray, k_F: float, r_c: float, r_v: float, r_s: float) -> PairSummary:
    """(f_F (batch, robots, 2), min distance (batch,), collisions (batch,)) with the dense numba kernel
    (``r_s``: the collision distance)."""
    if not HAVE_NUMBA:
        raise RuntimeError("pair_summary needs numba: pip install 'swarm-env[fast]'")
    bsz = positions.shape[0]
    f_F, min_d, coll = np.empty(positions.shape), np.empty(bsz), np.empty(bsz, dtype=np.int64)
    parallel, serial = pairs.dense_kernels()
    kernel = parallel if bsz * positions.shape[1] >= PARALLEL_MIN_ROBOTS else serial  # (jit.pick, inlined: a hot path)
    kernel(np.ascontiguousarray(positions, dtype=np.float64), float(k_F), float(r_c), float(r_v), float(r_s), f_F, min_d, coll)
    return PairSummary(f_F, min_d, coll)


def pair_summary_sparse(
    positions: np.ndarray, nb: Any, k_F: float, r_c: float, r_v: float, r_s: float, numba: bool = HAVE_NUMBA
) -> PairSummary:
    """:func:`pair_summary` over a :class:`~swarm_env.neighbours.NeighbourPairs` list (radius >= r_v):
    each pair's coefficient once, the forces per robot in parallel (also within one swarm). Bit-identical
    to the dense kernel. Without numba the same sums run in numpy (equal to round-off)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    bsz, n, _ = pos.shape
    n_pairs = len(nb.pair_b)
    coef, dist = np.empty(n_pairs), np.empty(n_pairs)
    inr = np.empty(n_pairs, dtype=np.bool_)
    out = PairSummary(np.empty(pos.shape), np.empty(bsz), np.empty(bsz, dtype=np.int64))
    f_F, min_d, coll = out
    if numba and HAVE_NUMBA:
        k = {name: pick(variants, bsz * n) for name, variants in pairs.sparse_kernels().items()}
        pp = pair_params(float(k_F), float(r_c), float(r_v), float(r_s))
        k["coef"](pos, nb.pair_b, nb.pair_i, nb.pair_j, pp, coef, inr, dist)
        k["force"](pos, nb.ptr, nb.nbr, nb.pid, coef, inr, f_F)
        k["min"](dist, nb.swarm_ptr, float(r_s), min_d, coll)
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
    return out


def _nearest_pair_distance(pos: np.ndarray) -> float:
    """The smallest distance between two robots of one swarm (k-d tree nearest neighbours)."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(pos).query(pos, k=2)
    d = pos[idx[:, 1]] - pos
    return float(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).min())


def extents(positions: np.ndarray) -> np.ndarray:
    """(l_x, l_y) of every swarm, (batch, 2): max minus min coordinate. numpy's reductions over the
    robot axis of a (batch, robots, 2) array are strided and cost far more than one loop (a sweep
    records them every step); both give the same numbers (max and min are exact)."""
    if not HAVE_NUMBA:
        return positions.max(axis=1) - positions.min(axis=1)  # type: ignore[no-any-return]
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    out = np.empty((pos.shape[0], 2))
    pick(state.extent_kernels(), pos.shape[0] * pos.shape[1])(pos, out)
    return out


def zoh_step_clipped(
    pos: np.ndarray, vel: np.ndarray, u: np.ndarray, umax: float, coefficients: tuple[float, float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(new positions, new velocities, clipped u) in one pass, or None if ``u`` is not finite: the
    operations of :func:`swarm_env.core.zoh_step` after ``np.clip``, in their order (the same bits)."""
    alpha, c_v, c_u, c_w = coefficients
    new_pos, new_vel, u_out = np.empty(pos.shape), np.empty(pos.shape), np.empty(pos.shape)
    parallel, serial = state.zoh_kernels()
    kernel = parallel if pos.shape[0] * pos.shape[1] >= PARALLEL_MIN_ROBOTS else serial
    c = np.ascontiguousarray
    bad = kernel(c(pos), c(vel), c(u, dtype=np.float64), float(umax), alpha, c_v, c_u, c_w, new_pos, new_vel, u_out)
    return None if bad else (new_pos, new_vel, u_out)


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
    parallel, serial = state.direction_kernels()
    kernel = parallel if pos.shape[0] * pos.shape[1] >= PARALLEL_MIN_ROBOTS else serial
    kernel(pos, int(axis), amplitude, wavelength, period, phase, t, out)
    return out
