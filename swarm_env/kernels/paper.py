"""The paper's condition swarm by swarm: each pair's row computed once, optionally the whole pipeline step.

Robot j's row for neighbour i is robot i's row for j with the normal negated: x_ji = -x_ij and
v_ji = -v_ij exactly in floating point, so the distance, h, the Lie derivative and the right-hand
side are the same numbers and the normal is exactly -n. Each pair's two rows are appended to the two
robots' own row lists as the pair loop meets it; since the outer loop runs over i in index order,
robot j receives its rows of i < j (ascending) before those of i > j (ascending): the rows in index
order, as the robot-by-robot kernel (:mod:`swarm_env.kernels.robots`) builds them, so the same rows
and the same solutions, without a second pass over all pairs to gather them.

With :class:`StepIO`'s ``forces`` (the pipeline's one-kernel step), the same pair loop also sums the
base model's pair term (:func:`swarm_env.kernels.pairs.pair_step`, in the dense pair kernel's order)
and each robot's nominal input is formed here as the pipeline's action map does.

The helpers are inlined from other modules: numba's on-disk cache does not see an edit of an
inlined function in another module, so after editing one clear the caches (``find swarm_env -name
'*.nb[ic]' -delete``) before comparing kernels (an installed release is compiled afresh).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from swarm_env.kernels import cbf, jit, pairs
from swarm_env.kernels.cbf import ROUNDOFF_BAND, CBFParams
from swarm_env.kernels.pairs import PairParams

__all__ = ["NO_PAIRS", "StepIO", "kernels"]

prange = range  # numba.prange once compiled

Array = NDArray[np.float64]


class StepIO(NamedTuple):
    """The pipeline step's part of the per-swarm kernel.

    ``forces`` turns it on. Inputs: ``on`` (batch,) which swarms are
    filtered, ``actions`` (batch, robots, 2) in action units, ``scale`` newtons per unit,
    ``residual`` (batch,) actions correct the base model, ``f_P`` the base model's field term and
    ``slot`` each filtered swarm's rank among them. Outputs: the start state's pair summary
    (``f_F``, ``min_d``, ``coll``, as :class:`~swarm_env.kernels.pairs.PairSummary`), ``u_all``
    every swarm's input (u_nom where not filtered) and ``u_nom_on`` the filtered swarms' nominal
    inputs. Without ``forces`` (:meth:`none`, as the kernel takes it) nothing here is read or written.
    """

    forces: bool
    on: NDArray[np.bool_]
    actions: Array
    scale: float
    residual: NDArray[np.bool_]
    f_P: Array
    slot: NDArray[np.int64]
    f_F: Array
    min_d: Array
    coll: NDArray[np.int64]
    u_all: Array
    u_nom_on: Array

    @classmethod
    @functools.cache
    def none(cls) -> tuple:
        """The kernel's step part switched off (arrays of the types the step passes, never touched)."""
        b1, f3, i1 = np.zeros(1, dtype=np.bool_), np.zeros((1, 1, 2)), np.zeros(1, dtype=np.int64)
        return tuple(cls(False, b1, f3, 1.0, b1, f3, i1, f3, np.zeros(1), i1, f3, f3))


#: Eq. (4)'s constants for the kernel without the step part (never read), as the kernel takes them.
NO_PAIRS = tuple(PairParams(1.0, 1.0, 1.0, 0.0, 1.0, 0.0))


def _swarm_pairs(pos, vel, b, g, prm, pp, forces, rows, f_F, rows_A, rows_b, rows_h, cnt):  # pragma: no cover
    """Swarm b's pair loop: with ``forces`` the pair summary (robot forces into f_F; returns the minimum
    d^2 and the collision count), with ``rows`` each pair within r_v's two rows of eq. (12)."""
    N = pos.shape[1]
    r_v2 = prm.r_v * prm.r_v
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
            if forces:
                md2, nc, fx, fy, force, cx, cy = pairs._pair_step(dx, dy, d2, pp, md2, nc, fx, fy)
                if force:
                    f_F[b, j, 0] -= cx
                    f_F[b, j, 1] -= cy
            if d2 > r_v2 or not rows:
                continue
            nx, ny, rhs, h = cbf.paper_row(dx, dy, d2, vel[b, j, 0] - vxi, vel[b, j, 1] - vyi, g, prm)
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
    return md2, nc


def _nominal_inputs(pos, vel, act, scale, residual, f_F, f_P, b, u_nom):  # pragma: no cover - compiled by numba
    """Swarm b's nominal inputs as the pipeline's action map forms them: (f_F + f_P) + scale a for a
    residual swarm, scale a otherwise. Returns (any input not finite, the number of state entries not
    finite) (:meth:`SafetyFilter.filter` checks the state before calling its kernels)."""
    bad = False
    n_bad_state = 0
    for i in range(pos.shape[1]):
        for e in range(2):
            ua = scale * act[b, i, e]
            if residual[b]:
                ua = (f_F[b, i, e] + f_P[b, i, e]) + ua
            u_nom[b, i, e] = ua
            if not math.isfinite(ua):
                bad = True
            if not (math.isfinite(pos[b, i, e]) and math.isfinite(vel[b, i, e])):
                n_bad_state += 1
                bad = True
    return bad, n_bad_state


def _paper_swarm_loop(state, params, pair, obs, out, step):  # pragma: no cover - compiled by numba
    """Every swarm's paper-condition QPs, 16 swarms per task. The arguments are plain tuples in the
    layouts of :class:`~swarm_env.kernels.cbf.CBFState`, ``CBFParams``, :class:`PairParams` (eq. 4),
    ``ObstacleRows``, ``QPOut`` and :class:`StepIO` (see :mod:`swarm_env.kernels` for why plain).

    Without ``step.forces`` ``state.u_nom`` is the input, every swarm is filtered and ``out`` is
    indexed by swarm. With it, ``state.u_nom`` receives the nominal inputs, only the swarms ``on``
    get rows and a QP (the others keep u = u_nom), and ``out`` holds those of the swarms ``on``
    only, in batch order (swarm b's at ``slot[b]``: the filter's report without a gather). Returns 0,
    or (``forces``) 2 if a position or velocity is not finite, else 1 if a nominal input is not
    finite (that swarm is not solved then).
    """
    prm = CBFParams(*params)
    pp = PairParams(*pair)
    pos, vel, u_nom, gamma = state[0], state[1], state[2], state[3]
    obs_n, obs_b, obs_h, obs_ok = obs[0], obs[1], obs[2], obs[3]
    out_u, status, n_active, n_cons, min_h, unsafe = out[0], out[1], out[2], out[3], out[4], out[5]
    forces, on, act, scale, residual, f_P, slot = step[0], step[1], step[2], step[3], step[4], step[5], step[6]
    f_F, min_d, coll, u_all, u_nom_on = step[7], step[8], step[9], step[10], step[11]
    B, N = pos.shape[0], pos.shape[1]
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
        soft = np.ones(M, dtype=np.bool_)  # ... and soft, but for the box rows solve_robot appends
        thr = np.empty(M)  # the enumeration's feasibility thresholds
        for b in range(c * CH, min(B, (c + 1) * CH)):
            rows = on[b] if forces else True
            md2, nc = _swarm_pairs(pos, vel, b, gamma[b], prm, pp, forces, rows, f_F, rows_A, rows_b, rows_h, cnt)
            if forces:
                min_d[b] = math.sqrt(md2)
                coll[b] = nc
                bad, bad_state = _nominal_inputs(pos, vel, act, scale, residual, f_F, f_P, b, u_nom)
                n_bad_state += bad_state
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
                un0 = min(max(u_nom[b, i, 0], -prm.umax), prm.umax)  # the nominal clipped to the box, as in _robot_loop
                un1 = min(max(u_nom[b, i, 1], -prm.umax), prm.umax)
                u0, u1, st, n_act, nk, mh = cbf.solve_robot(rows_A[i], rows_b[i], valid, soft, rows_h[i], thr, k, prm, un0, un1)
                if st == 0 and (un0 != u_nom[b, i, 0] or un1 != u_nom[b, i, 1]):
                    st = 1  # the clipped input was kept: the box constrained it
                out_u[s, i, 0] = u0
                out_u[s, i, 1] = u1
                status[s, i] = st
                n_active[s, i] = n_act
                n_cons[s, i] = nk
                min_h[s, i] = mh
                unsafe[s, i] = mh < -ROUNDOFF_BAND  # every row within r_v is in the QP
                if forces:
                    u_all[b, i, 0] = u0
                    u_all[b, i, 1] = u1
                    u_nom_on[s, i, 0] = u_nom[b, i, 0]
                    u_nom_on[s, i, 1] = u_nom[b, i, 1]
                for e in range(k, min(k + 4, M)):
                    soft[e] = True  # undo the box rows' soft = False for the next robot
    return 2 if n_bad_state else (1 if n_bad else 0)


@functools.cache
def kernels() -> tuple[Any, Any]:
    """(parallel, serial) builds of the per-swarm loop (after the helpers it inlines)."""
    cbf.inlined()
    pairs.inlined()
    g = globals()
    jit.bind_prange(g)
    for name in ("_swarm_pairs", "_nominal_inputs"):
        g[name] = jit.inline(g[name])
    return jit.jit_variants(_paper_swarm_loop)
