"""The batched simulation core: one implementation of the physics for every front end.

State is held as arrays shaped ``(batch, robots, 2)``; every function here is vectorized over
swarms and robots. The core is physics only: state, exact integration, pair geometry and the
field direction (computed once per state and kept in :attr:`SwarmCore.cache`, a :class:`StateCache`
that the base model, the filter, the tasks and the observations share). Controllers (:mod:`swarm_env.base_model`), tasks
(:mod:`swarm_env.tasks`) and the control pipeline (:mod:`swarm_env.pipeline`) sit on top of it.

Dynamics (eq. 1), m x'' + eta x' = u, are integrated *exactly* over one control period T_c with
the input held constant (zero-order hold). With a = eta / m and alpha = exp(-a T_c):

    v(t + T_c) = alpha v + (1 - alpha) u / eta
    x(t + T_c) = x + (1 - alpha) / a * v + (T_c - (1 - alpha) / a) * u / eta

which is the closed-form solution of the linear ODE, not an Euler step.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env import _accel
from swarm_env.config import SwarmConfig, sample_initial_positions
from swarm_env.fields import AttractantField, unit_gradient
from swarm_env.kernels.pairs import PairSummary
from swarm_env.neighbours import VERLET_SKIN, Edges, NeighbourPairs, VerletList, use_sparse

__all__ = [
    "COLLISION_TOL",
    "PairGeometry",
    "PairSummary",
    "StateCache",
    "SwarmCore",
    "aspect_ratio",
    "pair_geometry",
    "zoh_coefficients",
    "zoh_step",
]

#: A pair counts as a collision when closer than r_s - COLLISION_TOL (m). The safety filter holds
#: pairs on r_s up to round-off (far below COLLISION_TOL); such a pair is not a collision.
COLLISION_TOL = 1e-8

Array = NDArray[np.float64]


def zoh_coefficients(m: float, eta: float, T_c: float) -> tuple[float, float, float]:
    """(alpha, c_v, c_u) of the exact zero-order-hold step: x' = x + c_v v + c_u u, v' = alpha v + (1 - alpha) u / eta."""
    a = eta / m
    alpha = float(np.exp(-a * T_c))
    c_v = (1.0 - alpha) / a
    c_u = (T_c - c_v) / eta
    return alpha, c_v, c_u


def zoh_step(positions: Array, velocities: Array, u: Array, m: float, eta: float, T_c: float) -> tuple[Array, Array]:
    """Exact zero-order-hold step of m x'' + eta x' = u over T_c (see module docstring)."""
    alpha, c_v, c_u = zoh_coefficients(m, eta, T_c)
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


@dataclass(slots=True, eq=False)
class StateCache:
    """Quantities of a core's current state, each computed once by its owner and all dropped together
    whenever the state changes (:meth:`clear`). A slot is None until computed.

    Attributes:
        geometry: the dense :class:`PairGeometry` (:attr:`SwarmCore.geometry`).
        pairs: the :class:`~swarm_env.kernels.pairs.PairSummary` (:meth:`SwarmCore.pair_summary`).
        direction: the field direction at the robots (:meth:`SwarmCore.field_direction`).
        neighbours: the pairs within r_v (:attr:`SwarmCore.neighbours`), and their ``edges``
            (:func:`swarm_env.neighbours.edges`).
        base_forces: the base model's terms (:func:`swarm_env.base_model.base_forces`).
        components: connected components of each swarm's r_v graph (:func:`swarm_env.tasks.builtin.fragmented`).
        obstacles: every robot's nearest obstacle, (points, signed distances, outward normals)
            (:func:`swarm_env.base_model.nearest_obstacles`: f_O and the observation).
    """

    geometry: PairGeometry | None = None
    pairs: PairSummary | None = None
    direction: Array | None = None
    neighbours: NeighbourPairs | None = None
    edges: Edges | None = None
    base_forces: Any = None  # a swarm_env.base_model.BaseModelForces (a layer above the core)
    components: NDArray[np.int64] | None = None
    obstacles: tuple[Array, Array, Array] | None = None

    def clear(self) -> None:
        """Drop every slot (the state changed)."""
        self.geometry = self.pairs = self.direction = self.neighbours = self.edges = None
        self.base_forces = self.components = self.obstacles = None

    def __iter__(self) -> Iterator[str]:
        """The names of the filled slots."""
        return (f.name for f in fields(self) if getattr(self, f.name) is not None)


def aspect_ratio(positions: Array) -> Array:
    """rho = l_y / l_x: extents of the swarm along y and x (max minus min coordinate), shape (batch,)."""
    extent = _accel.extents(positions)
    return extent[:, 1] / np.maximum(extent[:, 0], 1e-12)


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
        >>> applied = core.step(np.zeros((4, 20, 2)))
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
        #: Quantities of the current state, computed once and dropped whenever the state changes.
        self.cache = StateCache()
        self.use_numba = _accel.HAVE_NUMBA  # the pair loop of f_F, min distance, collisions, and the step
        alpha, c_v, c_u = zoh_coefficients(config.m, config.eta, config.T_c)
        self._zoh = (alpha, c_v, c_u, (1.0 - alpha) / config.eta)
        self._umax = math.inf if config.u_max is None else float(config.u_max)
        self._verlet = VerletList(VERLET_SKIN)  # see neighbours

    # ------------------------------------------------------------------ state
    def reset(
        self,
        rng: np.random.Generator | None = None,
        indices: ArrayLike | None = None,
        positions: ArrayLike | None = None,
        velocities: ArrayLike | None = None,
    ) -> None:
        """Reset all swarms, or only those at ``indices`` (partial reset, as VMAS does), to time 0.

        Positions are ``positions`` (broadcastable to (k, robots, 2)) or drawn from ``rng`` with
        :func:`~swarm_env.config.sample_initial_positions`; velocities are ``velocities`` or zero.
        """
        idx = self._indices(indices)
        k = len(idx)
        if positions is None:
            if rng is None:
                raise ValueError("reset needs an rng or explicit positions")
            pos = sample_initial_positions(self.config, rng, k)
        else:
            pos = np.broadcast_to(np.asarray(positions, dtype=np.float64), (k, self.n_robots, 2))
        vel = 0.0 if velocities is None else np.broadcast_to(np.asarray(velocities, dtype=np.float64), (k, self.n_robots, 2))
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise ValueError("positions and velocities must be finite")
        self.positions[idx] = pos
        self.velocities[idx] = vel
        self._t0[idx] = 0.0
        self.steps[idx] = 0
        self.time[idx] = 0.0
        self._invalidate()

    def _indices(self, indices: ArrayLike | None) -> NDArray[np.int64]:
        if indices is None:
            return np.arange(self.batch_size)
        idx = np.atleast_1d(np.asarray(indices))
        if idx.dtype == np.bool_:
            if idx.shape != (self.batch_size,):
                raise ValueError(f"a boolean reset mask must have shape ({self.batch_size},), got {idx.shape}")
            return np.flatnonzero(idx)
        if not np.issubdtype(idx.dtype, np.integer):
            raise TypeError(f"reset indices must be ints or a boolean mask, got {indices!r}")
        idx = np.unique(idx)
        if idx.size and (idx.min() < 0 or idx.max() >= self.batch_size):
            raise ValueError(f"reset indices must be in [0, {self.batch_size}), got {indices!r}")
        return idx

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
        self._invalidate()

    def _invalidate(self) -> None:
        self.cache.clear()

    @property
    def sparse(self) -> bool:
        """Whether this core's swarms are large enough for the neighbour-list path
        (:data:`swarm_env.neighbours.SPARSE_MIN_ROBOTS`)."""
        return use_sparse(self.n_robots)

    @property
    def neighbours(self) -> NeighbourPairs:
        """A list of the robot pairs within r_v of the current state (a superset: consumers test distances).

        A Verlet list: built (k-d tree) with radius r_v + skin (skin = ``VERLET_SKIN`` r_v) and reused
        while no robot has moved more than skin / 2 since, which keeps every pair within r_v on it
        (its ``radius`` is the distance it still guarantees). Robots move a few millimetres per control
        period, so the tree is rebuilt every few tens of steps; a reset or a jump rebuilds it at once.
        """
        cache = self.cache
        if cache.neighbours is None:
            cache.neighbours = self._verlet.get(self.positions, self.config.r_v)
        return cache.neighbours

    def pair_summary(self) -> PairSummary | None:
        """(f_F, min distance, collisions), once per state: from the neighbour list for large swarms,
        else from the dense numba kernel (None without numba: the numpy reference then uses :attr:`geometry`)."""
        cache = self.cache
        if cache.pairs is None:
            cfg = self.config
            if self.sparse:
                cache.pairs = _accel.pair_summary_sparse(
                    self.positions, self.neighbours, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s - COLLISION_TOL, numba=self.use_numba
                )
            elif self.use_numba:
                cache.pairs = _accel.pair_summary(self.positions, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s - COLLISION_TOL)
        return cache.pairs

    # ------------------------------------------------------------------ per-state quantities
    @property
    def geometry(self) -> PairGeometry:
        """Pairwise geometry of the current state (computed once per state, cached)."""
        cache = self.cache
        if cache.geometry is None:
            cache.geometry = pair_geometry(self.positions, self.config.r_v)
        return cache.geometry

    def field_direction(self) -> Array:
        """grad c / ||grad c|| at every robot (the raw gradient if ``normalize_gradient`` is False), once per state."""
        cache = self.cache
        if cache.direction is None:
            cache.direction = unit_gradient(self.field, self.positions, self.time, self.config.normalize_gradient)
        return cache.direction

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
        u_in: Array = np.asarray(u, dtype=np.float64)
        if u_in.shape != self.positions.shape:
            raise ValueError(f"u must have shape {self.positions.shape}, got {u_in.shape}")
        cfg = self.config
        if self.use_numba:  # check, clip and step in one pass (same bits as the numpy lines below)
            stepped = _accel.zoh_step_clipped(self.positions, self.velocities, u_in, self._umax, self._zoh)
            if stepped is None:
                raise ValueError("u must be finite (got NaN or inf in the control input)")
            self.positions, self.velocities, applied = stepped
        else:
            if not np.all(np.isfinite(u_in)):
                raise ValueError("u must be finite (got NaN or inf in the control input)")
            applied = self.clip(u_in)
            self.positions, self.velocities = zoh_step(self.positions, self.velocities, applied, cfg.m, cfg.eta, cfg.T_c)
        self.steps = self.steps + 1
        self.time = self._t0 + self.steps * cfg.T_c
        self._invalidate()
        return applied

    # ------------------------------------------------------------------ metrics
    def min_distance(self) -> Array:
        """Minimum inter-robot distance of each swarm, (batch,)."""
        pairs = self.pair_summary() if self.cache.geometry is None else None
        return pairs.min_distance.copy() if pairs is not None else self.geometry.dist.min(axis=(1, 2))

    def collisions(self) -> NDArray[np.int64]:
        """Number of robot pairs closer than r_s - :data:`COLLISION_TOL` in each swarm, (batch,)."""
        pairs = self.pair_summary() if self.cache.geometry is None else None
        if pairs is not None:
            return pairs.collisions.copy()
        return (self.geometry.dist < self.config.r_s - COLLISION_TOL).sum(axis=(1, 2)) // 2

    def aspect_ratio(self) -> Array:
        """rho(t) = l_y / l_x of each swarm, (batch,)."""
        return aspect_ratio(self.positions)

    def state(self) -> Array:
        """Global state (batch, robots, 4): x, y, vx, vy per robot."""
        return np.concatenate([self.positions, self.velocities], axis=-1)
