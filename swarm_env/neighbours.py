"""Neighbour search for large swarms: the robot pairs closer than a radius, without all pairs.

For a swarm of N robots, the pairs within r_v are found with :class:`scipy.spatial.cKDTree`
(``query_pairs``): O(N log N) time and O(pairs) memory, where the dense path holds (batch, N, N)
arrays (800 MB per array at 10,000 robots). We use scipy's tree rather than a hand-written cell
list because it is C++, already a dependency, and insensitive to the swarm's extent: a grid of
side r_v over a swarm torn into debris kilometres apart would need billions of cells, the tree
does not care. Each swarm of a batch gets its own tree (a Python loop over swarms: for many small
swarms the dense numba kernels are faster, see :data:`SPARSE_MIN_ROBOTS`).

The result, :class:`NeighbourPairs`, lists every pair once (``i < j``) and, per robot, its
neighbours in ascending index order (CSR). Kernels that sum over neighbours in that order add the
same terms in the same order as the dense loops over ``j = 0 .. N-1``, so the sparse and dense
paths give bit-identical forces, CBF rows and observations (the tests check this).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SPARSE_MIN_ROBOTS",
    "VERLET_SKIN",
    "NeighbourPairs",
    "VerletList",
    "close_pairs",
    "nearest_neighbour",
    "neighbour_pairs",
    "use_sparse",
]

#: From this many robots per swarm on, the core, the CBF filter and the observations use the
#: neighbour list instead of loops over all pairs (benchmarks/bench_scale.py compares the two: below
#: it the dense numba loops win; above it the O(N^2) work dominates).
SPARSE_MIN_ROBOTS = 256


#: Skin of the cores' Verlet neighbour lists, as a fraction of r_v (see ``SwarmCore.neighbours``).
VERLET_SKIN = 0.2


def use_sparse(n_robots: int) -> bool:
    """Whether swarms of ``n_robots`` take the neighbour-list path."""
    return n_robots >= SPARSE_MIN_ROBOTS


@dataclass(frozen=True)
class NeighbourPairs:
    """Candidate pairs within ``radius`` of a batch of swarms.

    Attributes:
        radius: every pair closer than this is listed (the search radius, or less for a reused
            Verlet list); consumers still apply their own exact distance test.
        pair_b, pair_i, pair_j: (P,) swarm and robot indices of every pair, ``pair_i < pair_j``,
            grouped by swarm (in no particular order within a swarm).
        swarm_ptr: (batch + 1,) pairs of swarm b are ``swarm_ptr[b]:swarm_ptr[b + 1]``.
        ptr: (batch * robots + 1,) CSR offsets: the neighbours of robot i of swarm b are
            ``nbr[ptr[b * N + i]:ptr[b * N + i + 1]]``, in ascending order.
        nbr: (2P,) neighbour indices; pid: (2P,) the pair each entry belongs to.
    """

    radius: float
    n_robots: int
    pair_b: NDArray[np.int64]
    pair_i: NDArray[np.int64]
    pair_j: NDArray[np.int64]
    swarm_ptr: NDArray[np.int64]
    ptr: NDArray[np.int64]
    nbr: NDArray[np.int64]
    pid: NDArray[np.int64]

    @property
    def max_degree(self) -> int:
        """The largest number of neighbours of any robot."""
        return int(np.diff(self.ptr).max(initial=0))


def nearest_neighbour(positions: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Distance to and index of every robot's nearest other robot, each (batch, N): all pairs for
    small swarms, a k-d tree for large ones (the same answer; ties may pick another index)."""
    pos = np.asarray(positions, dtype=np.float64)
    bsz, n, _ = pos.shape
    if not use_sparse(n):
        d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
        d[:, np.arange(n), np.arange(n)] = np.inf
        return d.min(axis=-1), d.argmin(axis=-1)
    from scipy.spatial import cKDTree

    dist, idx = np.empty((bsz, n)), np.empty((bsz, n), dtype=np.int64)
    for b in range(bsz):
        _, nn = cKDTree(pos[b]).query(pos[b], k=2)
        j = np.where(nn[:, 0] == np.arange(n), nn[:, 1], nn[:, 0])  # coincident robots: either may come first
        idx[b] = j
        dist[b] = np.linalg.norm(pos[b, j] - pos[b], axis=-1)
    return dist, idx


def _check_radius(radius: object) -> None:
    if isinstance(radius, bool) or not isinstance(radius, int | float | np.floating | np.integer):
        raise TypeError(f"radius must be a real number, got {type(radius).__name__} {radius!r}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive finite distance, got {radius!r}")


def neighbour_pairs(positions: NDArray[np.float64], radius: float) -> NeighbourPairs:
    """Every pair of robots of the same swarm at most ``radius`` apart (and a few at the boundary
    beyond it: the tree's distance rounding differs from the kernels', so the radius is padded by
    1e-9 relative and consumers test the exact distance themselves). ``positions``: (batch, N, 2)."""
    from scipy.spatial import cKDTree

    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"positions must have shape (batch, robots, 2), got {pos.shape}")
    bsz, n, _ = pos.shape
    _check_radius(radius)
    r = radius * (1.0 + 1e-9) + 1e-12
    parts_i, parts_j, counts = [], [], np.zeros(bsz, dtype=np.int64)
    for b in range(bsz):
        # compact_nodes/balanced_tree False: faster to build, and queries stay O(log N) on swarm layouts
        tree = cKDTree(pos[b], compact_nodes=False, balanced_tree=False)
        pairs = tree.query_pairs(r, output_type="ndarray")
        parts_i.append(pairs[:, 0])
        parts_j.append(pairs[:, 1])
        counts[b] = len(pairs)
    # query_pairs returns i < j in no particular order; the pairs stay grouped by swarm (their order
    # within a swarm does not matter: sums run over the per-robot lists, minima and counts are exact)
    pi = np.concatenate(parts_i).astype(np.int64) if parts_i else np.zeros(0, np.int64)
    pj = np.concatenate(parts_j).astype(np.int64) if parts_j else np.zeros(0, np.int64)
    pb = np.repeat(np.arange(bsz, dtype=np.int64), counts)
    swarm_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    ptr, nbr, pid = _csr(pb * n + pi, pb * n + pj, pi, pj, bsz * n)
    return NeighbourPairs(float(radius), n, pb, pi, pj, swarm_ptr, ptr, nbr, pid)


class VerletList:
    """A neighbour list built with a skin and reused while it still covers the radius asked for.

    ``get(positions, radius)`` builds :func:`neighbour_pairs` with radius ``radius * (1 + skin)`` and
    returns it, on later calls, while no robot has moved more than ``d`` since the build with
    ``built radius - 2 d >= radius``: every pair now within ``radius`` was then within the built one
    (each robot moved at most d). The returned list's ``radius`` is the distance it still guarantees.
    A list more than ``1.5 (1 + skin)`` times wider than the radius asked for is rebuilt too (its extra
    pairs would cost every call after the radius shrank).
    A reset or a jump of the state shows as a large displacement and rebuilds the list at once; so
    does a change of shape (batch or swarm size). The core keeps one for r_v, the CBF filter one for
    the wider radius of the sampled condition.
    """

    def __init__(self, skin: float = VERLET_SKIN) -> None:
        if not (math.isfinite(skin) and skin > 0):
            raise ValueError(f"skin must be a positive fraction of the radius, got {skin!r}")
        self.skin = float(skin)
        # (positions at the build, the list): one attribute, read and replaced as a whole
        self._state: tuple[NDArray[np.float64], NeighbourPairs] | None = None

    @property
    def _listed(self) -> NeighbourPairs | None:
        """The list of the last build (None before the first)."""
        return None if self._state is None else self._state[1]

    def get(self, positions: NDArray[np.float64], radius: float) -> NeighbourPairs:
        _check_radius(radius)  # also when a cached list would be returned
        positions = np.asarray(positions, dtype=np.float64)
        state = self._state
        if state is not None and state[0].shape == positions.shape:
            built, listed = state
            d = positions - built
            disp = float(np.sqrt((d * d).sum(-1).max(initial=0.0)))
            still = listed.radius - 2.0 * disp
            # reused while it covers the radius, and not far wider than needed (a list built while the
            # radius was large would otherwise be kept, and paid for, after the radius shrank)
            if radius <= still <= 1.5 * (1.0 + self.skin) * radius:
                return dataclasses.replace(listed, radius=still)
        listed = neighbour_pairs(positions, radius * (1.0 + self.skin))
        self._state = (positions.copy(), listed)
        return listed


def _csr(gi, gj, pi, pj, size):
    """Both directions of every pair as per-robot lists sorted by neighbour index: (ptr, nbr, pid)."""
    from swarm_env import _accel

    if _accel.HAVE_NUMBA:
        return _csr_kernel()(gi, gj, pi, pj, size)
    src = np.concatenate([gi, gj])
    dst = np.concatenate([pj, pi])
    pid = np.concatenate([np.arange(len(gi)), np.arange(len(gi))]).astype(np.int64)
    order = np.lexsort((dst, src))
    ptr = np.zeros(size + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=size), out=ptr[1:])
    return ptr, dst[order].astype(np.int64), pid[order]


def _csr_loop(gi, gj, pi, pj, size):  # pragma: no cover - compiled by numba
    """Counting sort by robot (O(pairs)), then each list sorted by neighbour index (insertion sort for
    the short lists of r_v, ~6-20 entries; argsort for long ones)."""
    ptr = np.zeros(size + 1, dtype=np.int64)
    for p in range(gi.shape[0]):
        ptr[gi[p] + 1] += 1
        ptr[gj[p] + 1] += 1
    for r in range(size):
        ptr[r + 1] += ptr[r]
    fill = ptr[:-1].copy()
    nbr = np.empty(ptr[size], dtype=np.int64)
    pid = np.empty(ptr[size], dtype=np.int64)
    for p in range(gi.shape[0]):
        a = fill[gi[p]]
        nbr[a] = pj[p]
        pid[a] = p
        fill[gi[p]] = a + 1
        c = fill[gj[p]]
        nbr[c] = pi[p]
        pid[c] = p
        fill[gj[p]] = c + 1
    for r in range(size):
        lo, hi = ptr[r], ptr[r + 1]
        if hi - lo > 16:  # long lists (the sampled condition's wide radius): O(d log d), not O(d^2)
            order = np.argsort(nbr[lo:hi])
            nbr[lo:hi] = nbr[lo:hi][order]
            pid[lo:hi] = pid[lo:hi][order]
            continue
        for e in range(lo + 1, hi):
            v, q = nbr[e], pid[e]
            f = e - 1
            while f >= lo and nbr[f] > v:
                nbr[f + 1] = nbr[f]
                pid[f + 1] = pid[f]
                f -= 1
            nbr[f + 1] = v
            pid[f + 1] = q
    return ptr, nbr, pid


@functools.cache
def _csr_kernel():
    import numba

    return numba.njit(cache=True)(_csr_loop)


@dataclass(frozen=True)
class Edges:
    """Every listed neighbour entry of a core's state (both directions), with its exact geometry:
    ``src``/``dst`` global robot indices (b * N + i), ``dx``, ``dy`` of x_dst - x_src and ``dist``
    (the dense geometry's formula, so comparisons with r_v agree to the bit)."""

    src: NDArray[np.int64]
    dst: NDArray[np.int64]
    dx: NDArray[np.float64]
    dy: NDArray[np.float64]
    dist: NDArray[np.float64]


def edges(core: object) -> Edges:
    """:class:`Edges` of ``core.neighbours`` at the core's state (computed once per state, cached)."""
    cache = core.cache  # type: ignore[attr-defined]
    if cache.edges is None:
        nb = core.neighbours  # type: ignore[attr-defined]
        pos = core.positions  # type: ignore[attr-defined]
        b, n = pos.shape[:2]
        flat = pos.reshape(b * n, 2)
        src = np.repeat(np.arange(b * n), np.diff(nb.ptr))
        dst = (src // n) * n + nb.nbr
        dx = flat[dst, 0] - flat[src, 0]
        dy = flat[dst, 1] - flat[src, 1]
        d2 = dx * dx
        d2 += dy * dy
        cache.edges = Edges(src, dst, dx, dy, np.sqrt(d2))
    return cache.edges  # type: ignore[no-any-return]


def components_sparse(core: object, radius: float) -> NDArray[np.int64]:
    """Connected components of each swarm's graph of pairs within ``radius`` (<= the list's radius), (batch,),
    with scipy's graph search on the neighbour list."""
    e = edges(core)
    b, n = core.positions.shape[:2]  # type: ignore[attr-defined]
    keep = e.dist <= radius
    return components_from_edges(e.src[keep], e.dst[keep], b, n)


def components_from_edges(src: NDArray[np.int64], dst: NDArray[np.int64], batch: int, n: int) -> NDArray[np.int64]:
    """Connected components per swarm, (batch,), of the graph with edges (src, dst) between global
    robot indices b * n + i (scipy's graph search; an isolated robot is a component of its own)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(src), dtype=np.int8), (src, dst)), shape=(batch * n, batch * n)).tocsr()
    _, labels = connected_components(g, directed=False)
    # labels never mix swarms (no edge crosses them): count the distinct labels of each swarm
    first = np.zeros(batch * n, dtype=bool)
    _, idx = np.unique(labels, return_index=True)
    first[idx] = True
    return first.reshape(batch, n).sum(axis=1).astype(np.int64)


def close_pairs(positions: NDArray[np.float64], radius: float) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Every pair (swarm, i, j), i < j, of robots within ``radius`` of each other, from (batch, robots, 2)."""
    pos = np.asarray(positions, dtype=np.float64)
    b, n = pos.shape[:2]
    if not use_sparse(n):
        d2 = ((pos[:, :, None, :] - pos[:, None, :, :]) ** 2).sum(-1)
        s, i, j = np.nonzero(np.triu(d2 <= radius * radius, k=1))
        return s, i, j
    from scipy.spatial import cKDTree

    parts = []
    for k in range(b):
        pairs = cKDTree(pos[k]).query_pairs(radius, output_type="ndarray")
        parts.append(np.column_stack([np.full(len(pairs), k), pairs]))
    allp = np.concatenate(parts) if parts else np.zeros((0, 3), np.int64)
    return allp[:, 0], allp[:, 1], allp[:, 2]
