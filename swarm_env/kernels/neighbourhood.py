"""Kernels of what the built-in tasks read of each robot's neighbourhood: the K-nearest-neighbour block
of the observation, the neighbour terms of the reward and the number of connected components of each
swarm's r_v graph, each one pass over the pairs.

The neighbour block selects the K nearest by insertion into a sorted list of K (a partial selection,
not a full sort); a neighbour only moves ahead of a strictly farther one, so equal distances keep
ascending index order, the order of numpy's stable argsort. Its entries are copies of the geometry's
dx, dy and the same float64 differences v_j - v_i as the numpy path
(:func:`swarm_env.tasks.observations._nearest_dense`): the same bits. The reward terms sum the
deviations robot by robot in index order, where numpy sums pairwise: equal to round-off.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from swarm_env.kernels import jit

__all__ = ["component_kernels", "dense_block_kernels", "neighbour_term_kernels", "sparse_block_kernels"]

prange = range  # numba.prange once compiled


def _insert(sel_d, sel_j, cnt, kk, d, j):  # pragma: no cover - compiled by numba
    """Insert neighbour j at distance d into the sorted first ``cnt`` of (sel_d, sel_j) (at most kk kept);
    returns the new count. Ties go after the entries already there (ascending index when j ascends)."""
    if cnt == kk:
        if not d < sel_d[kk - 1]:
            return cnt
        p = kk - 1
    else:
        p = cnt
        cnt += 1
    while p > 0 and sel_d[p - 1] > d:
        sel_d[p] = sel_d[p - 1]
        sel_j[p] = sel_j[p - 1]
        p -= 1
    sel_d[p] = d
    sel_j[p] = j
    return cnt


def _dense_block_loop(dist, dx, dy, vel, r_v, block):  # pragma: no cover - compiled by numba
    """block (batch, robots, kk, 5): per robot its kk nearest neighbours within r_v, nearest first, as
    (dx, dy, dvx, dvy, 1); the slots left over stay as the caller made them (zeros)."""
    B, N, kk = dist.shape[0], dist.shape[1], block.shape[2]
    if kk == 0:
        return
    for b in prange(B):
        sel_d = np.empty(kk)
        sel_j = np.empty(kk, dtype=np.int64)
        for i in range(N):
            cnt = 0
            for j in range(N):
                d = dist[b, i, j]
                if d <= r_v and j != i:
                    cnt = _insert(sel_d, sel_j, cnt, kk, d, j)
            for s in range(cnt):
                j = sel_j[s]
                block[b, i, s, 0] = dx[b, i, j]
                block[b, i, s, 1] = dy[b, i, j]
                block[b, i, s, 2] = vel[b, j, 0] - vel[b, i, 0]
                block[b, i, s, 3] = vel[b, j, 1] - vel[b, i, 1]
                block[b, i, s, 4] = 1.0


def _sparse_block_loop(ptr, dst, dx, dy, dist, vel, r_v, block):  # pragma: no cover - compiled by numba
    """The block of :func:`_dense_block_loop` from a neighbour list in CSR order (robot r's edges are
    ``ptr[r]:ptr[r + 1]``, neighbours ascending; ``dst`` global robot indices, ``vel`` (robots, 2)),
    block (robots, kk, 5)."""
    R, kk = block.shape[0], block.shape[1]
    if kk == 0:
        return
    for r in prange(R):
        sel_d = np.empty(kk)
        sel_j = np.empty(kk, dtype=np.int64)
        cnt = 0
        for e in range(ptr[r], ptr[r + 1]):
            d = dist[e]
            if d <= r_v:
                cnt = _insert(sel_d, sel_j, cnt, kk, d, e)
        for s in range(cnt):
            e = sel_j[s]
            j = dst[e]
            block[r, s, 0] = dx[e]
            block[r, s, 1] = dy[e]
            block[r, s, 2] = vel[j, 0] - vel[r, 0]
            block[r, s, 3] = vel[j, 1] - vel[r, 1]
            block[r, s, 4] = 1.0


def _neighbour_terms_loop(dist, r_v, r_c, r_close, count, dev, close):  # pragma: no cover - compiled by numba
    """Per robot: neighbours within r_v, sum over them of ((d - r_c) / r_c)^2, robots closer than r_close."""
    B, N = dist.shape[0], dist.shape[1]
    for b in prange(B):
        for i in range(N):
            c, s, k = 0, 0.0, 0
            for j in range(N):
                d = dist[b, i, j]
                if j == i:
                    continue
                if d <= r_v:
                    c += 1
                    t = (d - r_c) / r_c
                    s += t * t
                if d < r_close:
                    k += 1
            count[b, i] = c
            dev[b, i] = s
            close[b, i] = k


def _components_loop(dist, r_v, out):  # pragma: no cover - compiled by numba
    """Connected components of each swarm's graph (edges: d <= r_v, i != j), by depth-first search."""
    B, N = dist.shape[0], dist.shape[1]
    for b in prange(B):
        seen = np.zeros(N, dtype=np.bool_)
        stack = np.empty(N, dtype=np.int64)
        n_comp = 0
        for start in range(N):
            if seen[start]:
                continue
            n_comp += 1
            seen[start] = True
            stack[0] = start
            top = 1
            while top > 0:
                top -= 1
                i = stack[top]
                for j in range(N):
                    if not seen[j] and j != i and dist[b, i, j] <= r_v:
                        seen[j] = True
                        stack[top] = j
                        top += 1
        out[b] = n_comp


@functools.cache
def _insert_inlined() -> Any:
    jit.bind_prange(globals())
    globals()["_insert"] = jit.inline(_insert)
    return globals()["_insert"]


@functools.cache
def dense_block_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the dense neighbour block."""
    _insert_inlined()
    return jit.jit_variants(_dense_block_loop)


@functools.cache
def sparse_block_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the neighbour block from a CSR neighbour list."""
    _insert_inlined()
    return jit.jit_variants(_sparse_block_loop)


@functools.cache
def neighbour_term_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the reward's neighbour terms."""
    jit.bind_prange(globals())
    return jit.jit_variants(_neighbour_terms_loop)


@functools.cache
def component_kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the connected-component count."""
    jit.bind_prange(globals())
    return jit.jit_variants(_components_loop)
