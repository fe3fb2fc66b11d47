"""Reference backend: every robot's QP (15) solved by cvxpy with the Clarabel solver.

Problems are built once per row count M with ``cp.Parameter`` s (DPP) and re-solved with new
parameter values, never rebuilt per step. Every solve's status is checked: Clarabel can stop at
its iteration limit on these small QPs (``user_limit``) with an answer far from the optimum, so a
non-optimal status is retried with equilibration off and more iterations, and then reported.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

__all__ = ["CvxpyQPSolver"]

_OK = ("optimal",)
_INFEASIBLE = ("infeasible", "infeasible_inaccurate")
SETTINGS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "max_iter": 200}
RETRY = {**SETTINGS, "equilibrate_enable": False, "max_iter": 2000}


class _Problems:
    def __init__(self, m: int, n_soft: int, rho: float, umax: float | None) -> None:
        import cvxpy as cp

        self.A = cp.Parameter((m, 2), name="A")
        self.b = cp.Parameter(m, name="b")
        self.u_hat = cp.Parameter(2, name="u_hat")
        u = cp.Variable(2, name="u")
        self.u = u
        box = [cp.abs(u) <= umax] if umax is not None else []
        self.hard = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u - self.u_hat)), [self.A @ u <= self.b, *box])
        # relaxation: slack on the soft (CBF) rows, box kept hard; the exact backend solves the same problem
        self.A_soft = cp.Parameter((max(n_soft, 1), 2), name="A_soft")
        self.b_soft = cp.Parameter(max(n_soft, 1), name="b_soft")
        s = cp.Variable(max(n_soft, 1), nonneg=True)
        self.relaxed = cp.Problem(
            cp.Minimize(0.5 * cp.sum_squares(u - self.u_hat) + 0.5 * rho * cp.sum_squares(s)),
            [self.A_soft @ u <= self.b_soft + s, *box],
        )
        assert self.hard.is_dpp() and self.relaxed.is_dpp()


class CvxpyQPSolver:
    """Solves QP (15) robot by robot with cvxpy + Clarabel. Status codes as in :mod:`.qp`,
    plus per-robot solver status strings in ``last_solver_status``."""

    def __init__(self, rho: float, umax: float | None) -> None:
        try:
            import cvxpy  # noqa: F401
        except ImportError as exc:  # pragma: no cover - cvxpy is a core dependency
            raise ImportError("backend='cvxpy' needs cvxpy and clarabel: pip install cvxpy clarabel") from exc
        self.rho = rho
        self.umax = umax
        self._cache: dict[tuple[int, int], _Problems] = {}
        self.last_solver_status: list[str] = []

    def _solve(self, problem) -> str:
        """Solve, retrying once with other settings; a raised SolverError never leaves a stale status."""
        import cvxpy as cp

        status = "solver_error"
        with warnings.catch_warnings():  # the status is checked below; cvxpy's "may be inaccurate" is noise
            warnings.simplefilter("ignore", UserWarning)
            for settings in (SETTINGS, RETRY):
                try:
                    problem.solve(solver=cp.CLARABEL, **settings)
                    status = problem.status
                except cp.error.SolverError:
                    status = "solver_error"  # cvxpy keeps the previous solve's status and values: ignore them
                if status in _OK or status in _INFEASIBLE:
                    break
        return status

    def solve(self, A: NDArray, b: NDArray, valid: NDArray, soft: NDArray, u_hat: NDArray) -> tuple[NDArray, NDArray, list[str]]:
        """Rows as for :func:`swarm_env.cbf.qp.solve_batch`, minus the box rows (handled as cp.abs)."""
        R, M, _ = A.shape
        out = np.empty((R, 2))
        status = np.zeros(R, dtype=np.int8)
        statuses: list[str] = []
        for r in range(R):
            rows = soft[r]  # the CBF rows; the valid non-soft rows are the actuator box, added as cp.abs
            a_r, b_r = A[r][rows], b[r][rows]
            soft_r = np.ones(len(b_r), dtype=bool)
            m = max(len(b_r), 1)
            key = (m, int(soft_r.sum()))
            probs = self._cache.get(key)
            if probs is None:
                probs = self._cache[key] = _Problems(m, key[1], self.rho, self.umax)
            pa, pb = np.zeros((m, 2)), np.ones(m)
            pa[: len(b_r)], pb[: len(b_r)] = a_r, b_r
            probs.A.value, probs.b.value, probs.u_hat.value = pa, pb, u_hat[r]
            st = self._solve(probs.hard)
            if st in _OK:
                out[r] = probs.u.value
                status[r] = 1 if self._any_active(a_r, b_r, out[r]) else 0
            elif st in _INFEASIBLE:
                ns = max(key[1], 1)
                sa, sb = np.zeros((ns, 2)), np.ones(ns)
                sa[: key[1]], sb[: key[1]] = a_r[soft_r], b_r[soft_r]
                probs.A_soft.value, probs.b_soft.value = sa, sb
                st = self._solve(probs.relaxed)
                if st in _OK:
                    out[r] = probs.u.value
                    status[r] = 2
                else:  # the relaxation failed too: report it; the filter falls back to the exact solver
                    out[r] = np.nan
                    status[r] = -1
                    st = f"relaxation_{st}"
            else:
                out[r] = np.nan
                status[r] = -1
            statuses.append(st)
        self.last_solver_status = statuses
        return out, status, statuses

    def _any_active(self, a_r: NDArray, b_r: NDArray, u: NDArray) -> bool:
        """Any CBF or actuator-box row active at u, with the exact backend's tolerance."""
        from swarm_env.cbf.qp import ACTIVE_TOL

        if len(b_r) and np.any(a_r @ u >= b_r - ACTIVE_TOL * (1.0 + np.abs(b_r))):
            return True
        return self.umax is not None and bool(np.any(np.abs(u) >= self.umax - ACTIVE_TOL * (1.0 + self.umax)))
