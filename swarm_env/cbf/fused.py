"""The safety filter's entry point to the fused CBF kernels: rows *and* QP of every robot in one pass.

The kernels (:mod:`swarm_env.kernels.robots`, robot by robot, any condition, optional neighbour
list; :mod:`swarm_env.kernels.paper`, swarm by swarm for the paper's condition, each pair's row once)
compute the rows of :func:`swarm_env.cbf.constraints.cbf_rows` and solve them with the scalar solver
of :mod:`swarm_env.kernels.qp`; the tests check them against the numpy builder + solver. Obstacle
rows (one per obstacle in range), which need the user's Python obstacle objects, are built in numpy
(:func:`swarm_env.cbf.constraints.obstacle_rows`) and passed in.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from swarm_env.kernels import jit, paper, robots
from swarm_env.kernels.cbf import ROUNDOFF_BAND, CBFParams, CBFState, ObstacleRows, QPOut

__all__ = ["AVAILABLE", "cbf_params", "filter_fused", "paper_build"]

AVAILABLE = jit.HAVE_NUMBA
_ONE_THREAD = False  # NUMBA_NUM_THREADS=1 was asked for (a sweep worker), set by _kernels()


@functools.cache
def _kernels() -> dict[str, tuple[Any, Any]]:
    """The (parallel, serial) builds of both fused kernels, compiled on first use."""
    global _ONE_THREAD
    out = {"robots": robots.kernels(), "paper_swarms": paper.kernels()}
    _ONE_THREAD = jit.one_thread()
    return out


def paper_build(n_robots: int) -> Any:
    """The per-swarm kernel's build for a batch of ``n_robots`` robots in all.

    numba's parallel build of this kernel runs faster than its serial build even on one thread (the
    cause is in numba's compile pipeline, not understood): with one numba thread (a sweep worker) there
    is no thread pool to pay for, so it runs at every batch size.
    """
    builds = _kernels()["paper_swarms"]  # first, as it sets _ONE_THREAD
    return jit.pick(builds, n_robots, prefer_parallel=_ONE_THREAD)


def cbf_params(config: Any, *, box: bool, rho: float, condition: str = "paper", box_shortcut: bool = True) -> CBFParams:
    """The kernels' :class:`~swarm_env.kernels.cbf.CBFParams` of a configuration and filter options."""
    umax = math.inf if not box else float(config.u_max)
    cond = 0 if condition == "paper" else 1
    return _cbf_params(
        float(config.T_c),
        float(config.m),
        float(config.eta),
        float(config.r_s),
        float(config.r_v),
        umax,
        float(rho),
        bool(box),
        bool(box_shortcut),
        cond,
    )


@functools.lru_cache(maxsize=64)
def _cbf_params(
    T_c: float, m: float, eta: float, r_s: float, r_v: float, umax: float, rho: float, box: bool, shortcut: bool, condition: int
) -> CBFParams:
    from swarm_env.core import zoh_coefficients

    _, c_v, c_u = zoh_coefficients(m, eta, T_c)
    return CBFParams(
        T_c=T_c,
        m=m,
        a=eta / m,
        r_s=r_s,
        r_v=r_v,
        umax=umax,
        rho=rho,
        box=box,
        shortcut=shortcut,
        condition=condition,
        c_v=float(c_v),
        c_u=float(c_u),
        k_z=T_c / eta,
        tau=m / eta,
    )


def _obstacle_rows(
    config: Any, pos: Any, vel: Any, gamma: Any, distance: float, box: bool, condition: str
) -> tuple[ObstacleRows, Any]:
    """The obstacle rows as the kernels take them, and which robots are outside the safe set of an obstacle
    ((batch, robots) bool; a sampled row with h < -ROUNDOFF_BAND that cannot bind is not passed on)."""
    bsz, n, _ = pos.shape
    if not config.obstacles:
        return ObstacleRows.none(bsz, n), None
    from swarm_env.cbf.constraints import obstacle_rows, sampled_obstacle_rows

    if condition == "paper":
        rows = obstacle_rows(config, pos, vel, gamma, distance)
    else:
        rows = sampled_obstacle_rows(config, pos, vel, gamma, distance, float(config.u_max) if box else None)
    normal, rhs, h, ok = rows
    unsafe = ((h < -ROUNDOFF_BAND) & (ok if condition == "paper" else True)).any(axis=-1)
    c = np.ascontiguousarray
    out = ObstacleRows(c(normal, dtype=np.float64), c(rhs, dtype=np.float64), c(h, dtype=np.float64), c(ok, dtype=np.bool_))
    return out, unsafe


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
    """Run the fused kernel; returns (u, status, n_active, n_constraints, min_h, unsafe), each (batch, robots, ...).

    ``neighbours`` (a :class:`~swarm_env.neighbours.NeighbourPairs` whose radius covers every pair that can
    give a row, see :func:`swarm_env.cbf.constraints.row_radius`) makes each robot visit only its listed
    neighbours instead of all robots; the rows, in the same order, and so the solutions are the same.
    ``pair_table`` (default: without a list, for the paper's condition) runs the per-swarm kernel,
    which computes each pair's row once per swarm; ``False`` forces the robot-by-robot loop (same bits).
    ``box_shortcut`` (paper's condition) solves without the box rows first where that provably gives the
    same answer (:func:`swarm_env.kernels.cbf.solve_robot`); ``False`` always solves with them (same bits).
    """
    if not AVAILABLE:
        raise RuntimeError("the fused CBF kernel needs numba: pip install 'swarm-env[fast]'")
    bsz, n, _ = pos.shape
    obs, obs_unsafe = _obstacle_rows(config, pos, vel, gamma, obstacle_distance, box, condition)
    prm = tuple(cbf_params(config, box=box, rho=rho, condition=condition, box_shortcut=box_shortcut))
    c = np.ascontiguousarray
    state = CBFState(c(pos, dtype=np.float64), c(vel, dtype=np.float64), c(u_nom, dtype=np.float64), c(gamma, dtype=np.float64))
    out = QPOut.empty(bsz, n)
    if pair_table is None:
        pair_table = neighbours is None and condition == "paper"
    if pair_table:
        if neighbours is not None or condition != "paper":
            raise ValueError("pair_table=True is the dense kernel of the paper's condition (no neighbour list)")
        paper_build(bsz * n)(tuple(state), prm, paper.NO_PAIRS, tuple(obs), tuple(out), paper.StepIO.none())
        return tuple(out)  # the paper's obstacle rows within range are all in the QP: min_h covers them
    n_obs = obs.ok.shape[2]
    if neighbours is not None:
        nb = robots.Neighbours(True, neighbours.ptr, neighbours.nbr, int(neighbours.max_degree + n_obs + 4))
    else:
        nb = robots.Neighbours(False, np.zeros(1, np.int64), np.zeros(1, np.int64), int(n - 1 + n_obs + 4))
    jit.pick(_kernels()["robots"], bsz * n)(tuple(state), prm, tuple(obs), tuple(nb), tuple(out))
    if obs_unsafe is not None:
        out.unsafe[...] |= obs_unsafe
    return tuple(out)
