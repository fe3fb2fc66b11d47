"""The batched simulation core: one implementation of the physics for every front end.

State is held as arrays shaped ``(batch, robots, 2)``; every function here is vectorized over
swarms and robots. The PettingZoo env, the Gymnasium env and its vector env, the CBF filter and the
frequency-response sweep all step a :class:`SwarmCore`.

Dynamics (eq. 1), m x'' + eta x' = u, are integrated *exactly* over one control period T_c with
the input held constant (zero-order hold). With a = eta / m and alpha = exp(-a T_c):

    v(t + T_c) = alpha v + (1 - alpha) u / eta
    x(t + T_c) = x + (1 - alpha) / a * v + (T_c - (1 - alpha) / a) * u / eta

which is the closed-form solution of the linear ODE, not an Euler step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import _accel
from swarm_env.config import SwarmConfig, make_layout
from swarm_env.fields import AttractantField, unit_gradient
from swarm_env.obstacles import nearest_obstacle_points

__all__ = ["BaseModelForces", "PairGeometry", "SwarmCore", "aspect_ratio", "pair_geometry", "zoh_step"]

Array = NDArray[np.float64]


def zoh_step(positions: Array, velocities: Array, u: Array, m: float, eta: float, T_c: float) -> tuple[Array, Array]:
    """Exact zero-order-hold step of m x'' + eta x' = u over T_c (see module docstring)."""
    a = eta / m
    alpha = np.exp(-a * T_c)
    c_v = (1.0 - alpha) / a
    c_u = (T_c - c_v) / eta
    new_pos = positions + c_v * velocities + c_u * u
    new_vel = alpha * velocities + ((1.0 - alpha) / eta) * u
    return new_pos, new_vel


@dataclass(frozen=True)
class PairGeometry:
    """Pairwise geometry of a batch of swarms (components kept apart: contiguous and fast).

    Attributes:
        dx, dy: components of x_ij = x_j - x_i, each (batch, robots, robots).
        dist: ||x_ij||, (batch, robots, robots), +inf on the diagonal.
        neighbours: ||x_ij|| <= r_v and j != i (the set N_i), (batch, robots, robots).
    """

    dx: Array
    dy: Array
    dist: Array
    neighbours: NDArray[np.bool_]

    @property
    def rel_pos(self) -> Array:
        """x_ij = x_j - x_i stacked, (batch, robots, robots, 2)."""
        return np.stack([self.dx, self.dy], axis=-1)


def pair_geometry(positions: Array, r_v: float) -> PairGeometry:
    """Compute :class:`PairGeometry` for positions of shape (batch, robots, 2)."""
    x = np.ascontiguousarray(positions[..., 0])
    y = np.ascontiguousarray(positions[..., 1])
    dx = x[:, None, :] - x[:, :, None]
    dy = y[:, None, :] - y[:, :, None]
    d2 = dx * dx
    d2 += dy * dy
    dist = np.sqrt(d2, out=d2)
    diag = np.arange(positions.shape[1])
    dist[:, diag, diag] = np.inf
    return PairGeometry(dx=dx, dy=dy, dist=dist, neighbours=dist <= r_v)


def aspect_ratio(positions: Array) -> Array:
    """rho = l_y / l_x: extents of the swarm along y and x (max minus min coordinate), shape (batch,)."""
    extent = positions.max(axis=1) - positions.min(axis=1)
    return extent[:, 1] / np.maximum(extent[:, 0], 1e-12)


@dataclass(frozen=True)
class BaseModelForces:
    """The three terms of the base model (eq. 2), each (batch, robots, 2)."""

    f_O: Array
    f_F: Array
    f_P: Array

    @property
    def total(self) -> Array:
        """u = f_O + f_F + f_P (eq. 2)."""
        return self.f_O + self.f_F + self.f_P

    @property
    def raw(self) -> Array:
        """u_hat = f_P + f_F (eq. 14): the reference input handed to the CBF QP."""
        return self.f_F + self.f_P

    def reference(self, filtered: bool) -> Array:
        """The paper's controller: eq. (14) behind the CBF (its obstacle rows replace f_O), eq. (2) without."""
        return self.raw if filtered else self.total


def interaction_force(geom: PairGeometry, k_F: float, r_c: float) -> Array:
    """f_F of eq. (4): -k_F sum_{j in N_i} (1/|d|^3 - 1/|d|^2) e^{-|d|} d_ij with d_ij = x_ij / r_c."""
    nb = geom.neighbours
    d = np.maximum(geom.dist[nb], 1e-9) / r_c  # coincident robots: finite coefficient times x_ij = 0
    inv = 1.0 / d
    coef = np.zeros_like(geom.dist)
    coef[nb] = inv * inv * (inv - 1.0) * np.exp(-d) * (-k_F / r_c)
    out = np.empty(geom.dist.shape[:2] + (2,))
    out[..., 0] = np.einsum("bij,bij->bi", coef, geom.dx)
    out[..., 1] = np.einsum("bij,bij->bi", coef, geom.dy)
    return out


def obstacle_force(config: SwarmConfig, positions: Array) -> tuple[Array, Array, Array]:
    """f_O of eq. (3) and the nearest obstacle points and distances it used."""
    points, dist = nearest_obstacle_points(config.obstacles, positions)
    x_io = points - positions
    inside = dist < config.d_o
    if not np.any(inside):
        return np.zeros_like(positions), points, dist
    d_o2 = config.d_o**2
    scale = np.where(inside, -config.k_O * (d_o2 - dist**2) / d_o2 / np.maximum(dist, 1e-12), 0.0)
    return scale[..., None] * x_io, points, dist


class SwarmCore:
    """A batch of ``batch_size`` swarms of ``config.n_robots`` robots, stepped together.

    Attributes:
        positions, velocities: float64 arrays (batch, robots, 2).
        time: simulated time of each swarm (batch,). steps: control periods since reset (batch,).
        field: the attractant field (replaceable, e.g. by the frequency-response evaluator).

    Example:
        >>> import numpy as np
        >>> from swarm_env import SwarmConfig
        >>> from swarm_env.core import SwarmCore
        >>> core = SwarmCore(SwarmConfig.paper_case(1), batch_size=4)
        >>> core.reset(np.random.default_rng(0))
        >>> applied = core.step(core.base_forces().total)
        >>> core.positions.shape
        (4, 20, 2)
    """

    def __init__(self, config: SwarmConfig, batch_size: int = 1, field: AttractantField | None = None) -> None:
        if not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) or batch_size < 1:
            raise ValueError(f"batch_size must be an int >= 1, got {batch_size!r}")
        self.config = config
        self.batch_size = int(batch_size)
        self.n_robots = config.n_robots
        self.field = config.make_field() if field is None else field
        shape = (self.batch_size, self.n_robots, 2)
        self.positions = np.zeros(shape)
        self.velocities = np.zeros(shape)
        self.time = np.zeros(self.batch_size)
        self.steps = np.zeros(self.batch_size, dtype=np.int64)
        self._t0 = np.zeros(self.batch_size)  # time = _t0 + steps * T_c: no drift from repeated additions
        self._nominal = make_layout(config) if config.layout != "random" else None
        self._geom: PairGeometry | None = None
        self._forces: BaseModelForces | None = None
        self._pairs: tuple[Array, Array, NDArray[np.int64]] | None = None
        self.use_numba = _accel.HAVE_NUMBA  # the pair loop of f_F, min distance, collisions

    # ------------------------------------------------------------------ state
    def reset(self, rng: np.random.Generator, indices: ArrayLike | None = None) -> None:
        """Reset all swarms, or only those at ``indices`` (partial reset, as VMAS does)."""
        if indices is None:
            idx = np.arange(self.batch_size)
        else:
            idx = np.atleast_1d(np.asarray(indices))
            if idx.dtype == np.bool_:
                if idx.shape != (self.batch_size,):
                    raise ValueError(f"a boolean reset mask must have shape ({self.batch_size},), got {idx.shape}")
                idx = np.flatnonzero(idx)
            idx = np.unique(idx)
            if idx.size and (idx.min() < 0 or idx.max() >= self.batch_size):
                raise ValueError(f"reset indices must be in [0, {self.batch_size}), got {indices!r}")
        k = len(idx)
        if self._nominal is None:
            nominal = np.stack([make_layout(self.config, rng) for _ in range(k)])
        else:
            nominal = np.broadcast_to(self._nominal, (k, self.n_robots, 2))
        noise = self.config.init_noise
        self.positions[idx] = nominal + rng.uniform(-noise, noise, size=(k, self.n_robots, 2))
        self.velocities[idx] = 0.0
        self._t0[idx] = 0.0
        self.steps[idx] = 0
        self.time[idx] = 0.0
        self._invalidate()

    def set_state(self, positions: ArrayLike, velocities: ArrayLike, time: ArrayLike | None = None) -> None:
        """Set the state directly (arrays broadcastable to (batch, robots, 2))."""
        shape = self.positions.shape
        pos = np.broadcast_to(np.asarray(positions, dtype=np.float64), shape)
        vel = np.broadcast_to(np.asarray(velocities, dtype=np.float64), shape)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise ValueError("positions and velocities must be finite")
        self.positions = pos.copy()
        self.velocities = vel.copy()
        if time is not None:
            self.time = np.broadcast_to(np.asarray(time, dtype=np.float64), (self.batch_size,)).copy()
            self._t0 = self.time - self.steps * self.config.T_c
        self._invalidate()

    def set_field(self, field: AttractantField) -> None:
        """Replace the attractant field (the evaluator injects the periodic field this way)."""
        if not (hasattr(field, "gradient") and hasattr(field, "value")):
            raise TypeError(f"field must have value() and gradient() methods, got {field!r}")
        self.field = field
        self._forces = None

    def _invalidate(self) -> None:
        self._geom = None
        self._forces = None
        self._pairs = None

    def _pair_summary(self) -> tuple[Array, Array, NDArray[np.int64]] | None:
        """f_F, min distance and collisions from the numba pair kernel (None without numba)."""
        if not self.use_numba:
            return None
        if self._pairs is None:
            cfg = self.config
            self._pairs = _accel.pair_summary(self.positions, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s)
        return self._pairs

    # ------------------------------------------------------------------ model
    @property
    def geometry(self) -> PairGeometry:
        """Pairwise geometry of the current state (computed once per state, cached)."""
        if self._geom is None:
            self._geom = pair_geometry(self.positions, self.config.r_v)
        return self._geom

    def base_forces(self) -> BaseModelForces:
        """The base model (eqs. 2-5) at the current state, cached until the state changes."""
        if self._forces is None:
            cfg = self.config
            f_O, _, _ = obstacle_force(cfg, self.positions)
            pairs = self._pair_summary()
            f_F = pairs[0] if pairs is not None else interaction_force(self.geometry, cfg.k_F, cfg.r_c)
            direction = unit_gradient(self.field, self.positions, self.time, cfg.normalize_gradient)
            self._forces = BaseModelForces(f_O=f_O, f_F=f_F, f_P=cfg.k_P * direction)
        return self._forces

    def clip(self, u: Array) -> Array:
        """Apply the actuator box |u_x|, |u_y| <= u_max (identity if u_max is None)."""
        if self.config.u_max is None:
            return u
        return np.clip(u, -self.config.u_max, self.config.u_max)

    def step(self, u: ArrayLike) -> Array:
        """Advance every swarm by one control period with input ``u`` (batch, robots, 2) held.

        ``u`` is clipped to the actuator box first; the clipped input is returned.
        Non-finite inputs raise ``ValueError``.
        """
        u = np.asarray(u, dtype=np.float64)
        if u.shape != self.positions.shape:
            raise ValueError(f"u must have shape {self.positions.shape}, got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("u must be finite (got NaN or inf in the control input)")
        u = self.clip(u)
        cfg = self.config
        self.positions, self.velocities = zoh_step(self.positions, self.velocities, u, cfg.m, cfg.eta, cfg.T_c)
        self.steps = self.steps + 1
        self.time = self._t0 + self.steps * cfg.T_c
        self._invalidate()
        return u

    # ------------------------------------------------------------------ metrics
    def min_distance(self) -> Array:
        """Minimum inter-robot distance of each swarm, (batch,)."""
        pairs = self._pair_summary() if self._geom is None else None
        return pairs[1].copy() if pairs is not None else self.geometry.dist.min(axis=(1, 2))

    def collisions(self) -> NDArray[np.int64]:
        """Number of robot pairs closer than r_s in each swarm, (batch,)."""
        pairs = self._pair_summary() if self._geom is None else None
        return pairs[2].copy() if pairs is not None else (self.geometry.dist < self.config.r_s).sum(axis=(1, 2)) // 2

    def aspect_ratio(self) -> Array:
        """rho(t) = l_y / l_x of each swarm, (batch,)."""
        return aspect_ratio(self.positions)

    def state(self) -> Array:
        """Global state (batch, robots, 4): x, y, vx, vy per robot."""
        return np.concatenate([self.positions, self.velocities], axis=-1)
