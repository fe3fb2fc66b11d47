"""The CBF safety filter as a pure, batched function: ``filter(positions, velocities, u_nominal)``."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.cbf import qp
from swarm_env.cbf.constraints import cbf_rows
from swarm_env.config import SwarmConfig

__all__ = ["BACKENDS", "CBFReport", "SafetyFilter"]

BACKENDS = ("exact", "cvxpy")


@dataclass(frozen=True)
class CBFReport:
    """What the filter did, per robot (arrays of shape (batch, robots, ...)).

    Attributes:
        u_nominal, u_safe: the input asked for and the one returned, (batch, robots, 2).
        n_active: number of active constraints at u_safe (CBF rows and actuator box rows).
        n_constraints: number of constraints in the robot's QP.
        min_h: smallest safety function h over the robot's CBF rows (inf if it has none).
        unsafe: the robot is outside the safe set: one of its pairs or obstacles has h below
            -ROUNDOFF_BAND (1e-6 m), whether or not its row is in the QP (see :class:`SafetyFilter`).
        feasible: the QP (15) had a solution (False: the relaxation was solved, or the solver failed).
        fallback: the relaxation (or, for cvxpy, the exact solver after a solver failure) was used.
        status: codes of :data:`swarm_env.cbf.qp.STATUS` (0 unconstrained, 1 optimal, 2 relaxed;
            -1 a cvxpy solver failure reported with ``on_solver_failure="report"``).
        solver_status: cvxpy status strings per robot (backend "cvxpy" only, else None).
    """

    u_nominal: NDArray[np.float64]
    u_safe: NDArray[np.float64]
    n_active: NDArray[np.int64]
    n_constraints: NDArray[np.int64]
    min_h: NDArray[np.float64]
    feasible: NDArray[np.bool_]
    fallback: NDArray[np.bool_]
    status: NDArray[np.int8]
    unsafe: NDArray[np.bool_]
    solver_status: NDArray[np.str_] | None = None

    @classmethod
    def of_exact(
        cls, u_nominal: Any, u_safe: Any, status: Any, n_active: Any, n_constraints: Any, min_h: Any, unsafe: Any
    ) -> CBFReport:
        """The report of the exact solver's outputs (no solver failure: feasible unless relaxed)."""
        return cls(u_nominal, u_safe, n_active, n_constraints, min_h, status != 2, status == 2, status, unsafe)

    def robot(self, b: int, i: int) -> dict:
        """The report of robot i of swarm b as a plain dict (what the wrappers put in infos)."""
        out = {
            "u_nominal": self.u_nominal[b, i].copy(),
            "u_safe": self.u_safe[b, i].copy(),
            "n_active": int(self.n_active[b, i]),
            "n_constraints": int(self.n_constraints[b, i]),
            "min_h": float(self.min_h[b, i]),
            "feasible": bool(self.feasible[b, i]),
            "fallback": bool(self.fallback[b, i]),
            "status": qp.STATUS.get(int(self.status[b, i]), "solver_error"),
            "unsafe": bool(self.unsafe[b, i]),
        }
        if self.solver_status is not None:
            out["solver_status"] = str(self.solver_status[b, i])
        return out


#: Largest neighbour list (directed entries) the filter builds; beyond it the dense loop runs.
MAX_LIST_ENTRIES = 50_000_000


def _state_array(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """``value`` as a float64 array; a float type narrower than float64 (or complex) is refused."""
    arr = np.asarray(value)
    if arr.dtype.kind == "c" or (arr.dtype.kind == "f" and arr.dtype.itemsize < 8):
        raise TypeError(
            f"{name} must be float64, got {arr.dtype}: {arr.dtype} values near 50 m are "
            f"{float(np.spacing(np.abs(np.asarray(50.0, dtype=arr.dtype)))):.1e} m apart, far more than the "
            f"filter's round-off margin (1e-6 m); pass the float64 state (the core's), not a rounded observation"
        )
    return np.asarray(arr, dtype=np.float64)


def _list_pays(pos: NDArray[np.float64], radius: float) -> bool:
    """Whether a neighbour list of this radius is worth building: fewer expected neighbours per robot
    than a quarter of the swarm (else the dense loop visits hardly more pairs, without the sort), and
    fewer entries in all than :data:`MAX_LIST_ENTRIES` (about 24 bytes each). The expectation uses the
    robots' density over each swarm's bounding box (an estimate: clustered swarms have more)."""
    if not math.isfinite(radius):
        return False
    from swarm_env._accel import extents

    bsz, n, _ = pos.shape
    ext = extents(pos)
    area = np.maximum(ext[:, 0], radius) * np.maximum(ext[:, 1], radius)
    per_robot = np.minimum(n / area * math.pi * radius * radius, n - 1)
    return bool(per_robot.max() < 0.25 * n and per_robot.sum() * n < MAX_LIST_ENTRIES)


class SafetyFilter:
    r"""Decentralized CBF safety filter around any nominal input: one small QP per robot,

        u_i = argmin 1/2 ||u - u_nom,i||^2  s.t.  a_ij . u <= b_ij  for the robot's pairs and obstacles,
                                                  |u_x|, |u_y| <= u_max  (the actuator box),

    with the rows of one of two conditions (:mod:`swarm_env.cbf.constraints` derives both):

    * ``"sampled"`` (default): exact under the zero-order hold the core integrates. The *safe set*
      is every pair's coasting segment [x_ij, x_ij + (m/eta) v_ij] (where the pair would slide with
      u = 0) outside the r_s disc, and every robot's segment outside each obstacle's
      ``obstacle_distance``. From a state inside it, for any nominal input and any gamma > 0: no pair
      comes closer than r_s (no robot closer to an obstacle than ``obstacle_distance``) at the
      samples or between them, and every QP is feasible (u = 0 satisfies its rows, to the solvers'
      tolerance). gamma sets
      how fast the margin may be used up: h_{k+1} >= (1 - min(gamma T_c, 1)) h_k. Outside the safe
      set the robot is reported (``report.unsafe``), and its rows ask for the fastest recovery the
      actuator box allows (back to r_s within the period where the box can do it, else full force
      along the pair's line); nothing is guaranteed until the state is back inside, and a robot
      squeezed between two such pairs can get an infeasible QP (solved through the relaxation).
    * ``"paper"``: the paper's QP (15), eq. (12) for the neighbours within r_v, on the
      continuous-time derivative of h from eq. (9). The input is then held for T_c, so it can cross
      r_s between samples (and does under full-force inputs, or for gamma T_c > 1, as the paper's
      Fig. 3 shows); ``report.unsafe`` marks eq. (9)'s h < -ROUNDOFF_BAND.

    Beyond the paper: one row per nearby obstacle, and the actuator box as four rows (on by default:
    without it a robot squeezed between two neighbours closing from opposite sides can get a feasible
    QP whose only solutions are huge inputs that eject it from the swarm).

    Args:
        config: the swarm's :class:`~swarm_env.SwarmConfig` (gives m, eta, T_c, r_s, r_v, u_max, obstacles).
        gamma: the CBF parameter gamma > 0; a scalar or one value per swarm (shape (batch,)).
        backend: "exact" (default; closed-form batched active-set enumeration, numba-compiled if
            numba is installed) or "cvxpy" (the reference: cvxpy + Clarabel, one QP per robot).
        actuator_box: add the box rows (default True; needs config.u_max).
        obstacle_distance: safe distance to obstacles (default r_s / 2, the radius of a robot's
            r_s disc).
        relaxation_weight: rho of the infeasibility relaxation
            min 1/2 ||u - u_nom||^2 + rho/2 sum max(0, a.u - b)^2 over the CBF rows (box kept hard).
        on_solver_failure: backend "cvxpy" only. ``"exact"`` (default): where Clarabel fails, use the
            exact solver's answer and report ``fallback``; ``"report"``: keep cvxpy independent and
            return NaN inputs with status -1 ("solver_error") for those robots (what the
            backend-agreement tests use: a failure is counted, never replaced).
        condition: ``"sampled"`` (default) or ``"paper"``, see above.
        use_numba: the fused numba kernels (None: if installed) or the numpy builder and solver
            (False); both give the same rows and answers.

    >>> import numpy as np
    >>> from swarm_env import SwarmConfig
    >>> from swarm_env.cbf import SafetyFilter
    >>> cfg = SwarmConfig(n_robots=2)
    >>> flt = SafetyFilter(cfg, gamma=5.0)
    >>> pos = np.array([[[0.0, 0.0], [0.85, 0.0]]])
    >>> push = np.array([[[50.0, 0.0], [-50.0, 0.0]]])  # drive the robots into each other
    >>> u, report = flt.filter(pos, np.zeros_like(pos), push)
    >>> bool(abs(u[0, 0, 0]) < 50.0), int(report.n_active[0, 0])
    (True, 1)
    """

    def __init__(
        self,
        config: SwarmConfig,
        gamma: ArrayLike = 5.0,
        backend: str = "exact",
        *,
        actuator_box: bool = True,
        obstacle_distance: float | None = None,
        relaxation_weight: float = 1e4,
        use_numba: bool | None = None,
        on_solver_failure: str = "exact",
        condition: str = "sampled",
    ) -> None:
        if not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        self.config = config
        self.gamma = self._check_gamma(gamma)
        self.backend = backend
        if actuator_box and config.u_max is None:
            raise ValueError("actuator_box=True needs config.u_max (got None): set u_max or actuator_box=False")
        self.actuator_box = bool(actuator_box)
        od = config.r_s / 2 if obstacle_distance is None else float(obstacle_distance)
        if not np.isfinite(od) or od < 0:
            raise ValueError(f"obstacle_distance must be >= 0, got {obstacle_distance!r}")
        self.obstacle_distance = od
        if not (np.isfinite(relaxation_weight) and relaxation_weight > 0):
            raise ValueError(f"relaxation_weight must be > 0, got {relaxation_weight!r}")
        self.relaxation_weight = float(relaxation_weight)
        self.use_numba = use_numba
        from swarm_env.cbf.constraints import CONDITIONS

        if condition not in CONDITIONS:
            raise ValueError(
                f"condition must be one of {CONDITIONS} ('paper': eq. 12; 'sampled': exact under zero-order hold), "
                f"got {condition!r}"
            )
        self.condition = condition
        if condition == "sampled" and not actuator_box and config.u_max is not None:
            raise ValueError(
                "condition='sampled' with actuator_box=False: the actuator clips inputs at u_max = "
                f"{config.u_max}, which would undo the rows; keep the box in the QP (actuator_box=True)"
            )
        if on_solver_failure not in ("exact", "report"):
            raise ValueError(f"on_solver_failure must be 'exact' or 'report', got {on_solver_failure!r}")
        self.on_solver_failure = on_solver_failure
        # with numba (and not refused): rows and QP in one fused kernel; otherwise numpy rows + solver
        self._fused = qp.HAVE_NUMBA and use_numba is not False and backend == "exact"
        self._umax = config.u_max if self.actuator_box else None
        from swarm_env.neighbours import VerletList

        self._wide_list = VerletList()
        self._cvxpy = None
        if backend == "cvxpy":
            from swarm_env.cbf.cvxpy_backend import CvxpyQPSolver

            self._cvxpy = CvxpyQPSolver(self.relaxation_weight, self._umax)

    @staticmethod
    def _check_gamma(gamma: ArrayLike) -> NDArray[np.float64]:
        if isinstance(gamma, bool | str | bytes) or gamma is None:
            raise TypeError(f"gamma must be a positive number or array, got {gamma!r}")
        try:
            g = np.asarray(gamma, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"gamma must be a positive number or array, got {gamma!r}") from None
        if g.ndim > 1 or not np.isfinite(g).all() or (g <= 0).any():  # methods: less call overhead per step
            raise ValueError(f"gamma must be > 0 and finite (a scalar or one value per swarm), got {gamma!r}")
        return g

    def filter(
        self,
        positions: ArrayLike,
        velocities: ArrayLike,
        u_nominal: ArrayLike,
        gamma: ArrayLike | None = None,
        *,
        geometry: Any = None,
        neighbours: Any = None,
    ) -> tuple[NDArray[np.float64], CBFReport]:
        """Safe inputs for every robot: arrays (batch, robots, 2) in, ``(u_safe, report)`` out.

        ``gamma`` overrides the filter's gamma for this call. ``geometry`` is the
        :class:`~swarm_env.core.PairGeometry` of ``positions`` if the caller has it (the numpy path
        then does not recompute it); ``neighbours`` likewise a
        :class:`~swarm_env.neighbours.NeighbourPairs` list (used if its radius covers :meth:`row_radius`).
        Swarms of :data:`~swarm_env.neighbours.SPARSE_MIN_ROBOTS` robots or more visit only the pairs
        within that radius (same rows, same solutions). Non-finite inputs raise ``ValueError``.

        Positions and velocities must be float64 (or exact integers): a float32 position near 50 m is
        rounded by up to 4e-6 m, more than the round-off band the rows allow, so a float32 state is
        refused with ``TypeError`` rather than filtered without the guarantee. Nominal inputs of any
        finite size and float type are taken; with the actuator box they are clipped to it before the
        projection (the input the actuator would apply), under both conditions. The answer is unchanged
        for inputs inside the box, which is every input of the paper's reproduction.
        """
        pos = _state_array(positions, "positions")
        vel = _state_array(velocities, "velocities")
        u_nom = np.asarray(u_nominal, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[-1] != 2:
            raise ValueError(f"positions must have shape (batch, robots, 2), got {pos.shape}")
        if vel.shape != pos.shape or u_nom.shape != pos.shape:
            raise ValueError(
                f"velocities and u_nominal must have the shape of positions {pos.shape}, got {vel.shape} and {u_nom.shape}"
            )
        if not np.isfinite(u_nom).all():
            raise ValueError("u_nominal must be finite (got NaN or inf)")
        if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
            raise ValueError("positions and velocities must be finite")
        bsz, n, _ = pos.shape
        g = self.gamma if gamma is None else self._check_gamma(gamma)
        if g.ndim == 1 and g.shape[0] != bsz:
            raise ValueError(f"gamma has {g.shape[0]} values but the batch has {bsz} swarms")
        g = np.broadcast_to(g, (bsz,))
        if self._fused:  # the kernels clip the nominal inputs to the box themselves
            return self._filter_fused(pos, vel, u_nom, g, neighbours)
        umax = self._umax
        clip = umax is not None  # the QP projects what the actuator can apply (inside the box: unchanged)
        u_hat = np.clip(u_nom, -umax, umax) if umax is not None else u_nom
        u, report = self._filter_numpy(pos, vel, u_nom, u_hat, g, geometry)
        if clip:
            boxed = (report.status == 0) & (u_hat != u_nom).any(axis=-1)
            if boxed.any():  # the clipped input was kept: the box constrained it (status "optimal", as cvxpy says)
                report = dataclasses.replace(report, status=np.where(boxed, np.int8(1), report.status))
        return u, report

    def _filter_fused(
        self, pos: NDArray[np.float64], vel: NDArray[np.float64], u_nom: NDArray[np.float64], g: Any, neighbours: Any
    ) -> tuple[NDArray[np.float64], CBFReport]:
        """Rows and QPs in the fused kernel (numba), with a neighbour list on large swarms."""
        from swarm_env.cbf.fused import filter_fused
        from swarm_env.neighbours import use_sparse

        nb = None
        if use_sparse(pos.shape[1]):
            radius = self.row_radius(vel, g)
            fits = neighbours is not None and neighbours.radius >= radius
            # otherwise the filter's own Verlet list (the sampled condition's radius is wider than
            # the caller's): reused across steps rather than rebuilt (a k-d tree) every step; judged at
            # the radius it is built with (+ skin)
            if fits or _list_pays(pos, radius * (1.0 + self._wide_list.skin)):
                nb = neighbours if fits else self._wide_list.get(pos, radius)
        u, status, n_active, n_cons, min_h, unsafe = filter_fused(
            self.config,
            pos,
            vel,
            u_nom,
            np.ascontiguousarray(g, dtype=np.float64),
            obstacle_distance=self.obstacle_distance,
            box=self.actuator_box,
            rho=self.relaxation_weight,
            condition=self.condition,
            neighbours=nb,
        )
        return u.copy(), CBFReport.of_exact(u_nom.copy(), u, status, n_active, n_cons, min_h, unsafe)

    def _filter_numpy(
        self, pos: NDArray[np.float64], vel: NDArray[np.float64], u_nom: NDArray[np.float64], u_hat: Any, g: Any, geometry: Any
    ) -> tuple[NDArray[np.float64], CBFReport]:
        """Rows built in numpy (:func:`cbf_rows`), solved by the exact solver or cvxpy."""
        bsz, n, _ = pos.shape
        rows = cbf_rows(
            self.config,
            pos,
            vel,
            g,
            obstacle_distance=self.obstacle_distance,
            include_box=self.actuator_box,
            geometry=geometry,
            condition=self.condition,
            u_nominal=u_hat,
        )
        M = rows.b.shape[-1]
        R = bsz * n
        A, b = rows.A.reshape(R, M, 2), rows.b.reshape(R, M)
        valid, soft = rows.valid.reshape(R, M), rows.soft.reshape(R, M)
        u_hat = u_hat.reshape(R, 2)
        u, status, n_active = qp.solve_batch(A, b, valid, soft, u_hat, self._umax, self.relaxation_weight, self.use_numba)
        solver_status = None
        fallback = status == 2
        if self._cvxpy is not None:
            u_cp, st_cp, names = self._cvxpy.solve(A, b, valid, soft, u_hat)
            failed = st_cp < 0
            if self.on_solver_failure == "exact":
                u = np.where(failed[:, None], u, u_cp)  # a failed cvxpy solve falls back to the exact answer
                status = np.where(failed, status, st_cp).astype(np.int8)
                fallback = (status == 2) | failed
            else:  # independent reference: failures stay failures (NaN input, status -1)
                u = u_cp
                status = st_cp.astype(np.int8)
                fallback = status == 2
            solver_status = np.array(names).reshape(bsz, n)
            lhs = np.einsum("rmk,rk->rm", A, u)
            n_active = (valid & (lhs >= b - qp.ACTIVE_TOL * (1.0 + np.abs(b)))).sum(-1)
        min_h = rows.h.min(axis=-1) if M else np.full((bsz, n), np.inf)
        feasible = (status != 2) & (status >= 0)
        report = CBFReport(
            u_nominal=u_nom.copy(),
            u_safe=u.reshape(bsz, n, 2),
            n_active=n_active.reshape(bsz, n),
            n_constraints=valid.sum(-1).reshape(bsz, n),
            min_h=min_h,
            feasible=feasible.reshape(bsz, n),
            fallback=fallback.reshape(bsz, n),
            status=status.reshape(bsz, n),
            unsafe=rows.unsafe,
            solver_status=solver_status,
        )
        return report.u_safe.copy(), report

    def row_radius(self, velocities: ArrayLike, gamma: ArrayLike) -> float:
        """The distance beyond which no pair of robots can give a constraint row, for this batch.

        "paper": r_v (eq. 12 uses the neighbours within r_v). "sampled": the right-hand side of a row is
        at least lam (||c|| - r_s) / (2 k_z) (``constraints`` module docstring: c_u <= k_z, the clamped
        terms are >= 0), with ||c|| >= d - ||z_ij|| and ||z_ij|| <= 2 (m/eta) max ||v||; a row whose
        right-hand side reaches sqrt(2) u_max cannot bind inside the actuator box and is skipped, so
        pairs farther than r_s + 2 (m/eta) max ||v|| + 2 sqrt(2) k_z u_max / lam give none. Without
        the box there is no such bound (inf: every pair is visited).
        """
        cfg = self.config
        if self.condition == "paper":
            return float(cfg.r_v)
        if not self.actuator_box or cfg.u_max is None:
            return math.inf
        v = np.asarray(velocities, dtype=np.float64)
        if not np.all(np.isfinite(v)):
            raise ValueError("velocities must be finite")
        g = self._check_gamma(gamma)
        vmax = float(np.sqrt((v * v).sum(-1)).max(initial=0.0))
        lam = float(np.minimum(g * cfg.T_c, 1.0).min())
        k_z = cfg.T_c / cfg.eta
        r = cfg.r_s + 2.0 * (cfg.m / cfg.eta) * vmax + 2.0 * math.sqrt(2.0) * k_z * float(cfg.u_max) / lam
        return r * (1.0 + 1e-6) + 1e-9

    def __call__(self, positions, velocities, u_nominal, gamma=None):
        return self.filter(positions, velocities, u_nominal, gamma)

    def __repr__(self) -> str:
        return (
            f"SafetyFilter(gamma={self.gamma.tolist()}, backend={self.backend!r}, condition={self.condition!r}, "
            f"actuator_box={self.actuator_box})"
        )
