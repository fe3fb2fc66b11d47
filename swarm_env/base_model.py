"""The paper's base model (eqs. 2-5): the controller every front end hands out as the reference action.

    u_i = f_O + f_F + f_P                                    (2)
    f_O = k_O (d_o^2 - d^2) / d_o^2 * n_out   for d < d_o    (3)  (d: distance to the nearest obstacle,
                                                                   n_out: away from it; full k_O inside a solid obstacle)
    f_F = -k_F sum_{j in N_i} (1/|d_ij|^3 - 1/|d_ij|^2) e^{-|d_ij|} d_ij,  d_ij = x_ij / r_c     (4)
    f_P = k_P grad c / ||grad c||                                                               (5)

Behind the CBF filter the paper drops f_O (its constraints replace it) and hands the QP
u_hat = f_P + f_F (eq. 14). All terms are computed once per state and kept in the core's cache, so the
filter, the reference action and the observations share them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.core import PairGeometry, SwarmCore
from swarm_env.obstacles import nearest_obstacle

__all__ = ["BaseModelForces", "base_forces", "field_term", "interaction_force", "nearest_obstacles", "obstacle_force"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BaseModelForces:
    """The three terms of the base model (eq. 2), each (batch, robots, 2)."""

    f_O: Array
    f_F: Array
    f_P: Array
    #: f_O is zero everywhere (no obstacles): :attr:`total` skips adding it (0 + x is x).
    obstacle_free: bool = False

    @property
    def total(self) -> Array:
        """u = f_O + f_F + f_P (eq. 2)."""
        if self.obstacle_free:
            return self.f_F + self.f_P
        return self.f_O + self.f_F + self.f_P

    @property
    def raw(self) -> Array:
        """u_hat = f_P + f_F (eq. 14): the reference input handed to the CBF QP."""
        return self.f_F + self.f_P

    def reference(self, filtered: bool | NDArray[np.bool_]) -> Array:
        """The paper's controller: eq. (14) behind the CBF (its obstacle rows replace f_O), eq. (2) without.

        ``filtered`` may be one flag or one per swarm, shape (batch,).
        """
        if isinstance(filtered, bool | np.bool_):
            return self.raw if filtered else self.total
        if self.obstacle_free:  # total is raw, the same sum of the same two arrays
            return self.raw
        return np.where(np.asarray(filtered)[:, None, None], self.raw, self.total)


def interaction_force(geom: PairGeometry, k_F: float, r_c: float) -> Array:
    """f_F of eq. (4) from dense pair geometry (the numpy reference of the numba pair kernel)."""
    nb = geom.neighbours
    d = np.maximum(geom.dist[nb], 1e-9) / r_c  # coincident robots: finite coefficient times x_ij = 0
    inv = 1.0 / d
    coef = np.zeros_like(geom.dist)
    coef[nb] = inv * inv * (inv - 1.0) * np.exp(-d) * (-k_F / r_c)
    out = np.empty(geom.dist.shape[:2] + (2,))
    out[..., 0] = np.einsum("bij,bij->bi", coef, geom.dx)
    out[..., 1] = np.einsum("bij,bij->bi", coef, geom.dy)
    return out


def obstacle_force(config: SwarmConfig, positions: Array, nearest: tuple[Array, Array, Array] | None = None) -> Array:
    """f_O of eq. (3), from the nearest obstacle by signed distance.

    Outside an obstacle this is eq. (3) as written, -k_O (d_o^2 - ||x_io||^2) / d_o^2 x_io / ||x_io||,
    i.e. away from the nearest obstacle point. Inside a solid obstacle (negative signed distance,
    e.g. a :class:`~swarm_env.Circle`) the robot is pushed out along the outward normal with the full k_O.
    ``nearest``: :func:`~swarm_env.obstacles.nearest_obstacle` of ``positions`` if the caller has it.
    """
    if not config.obstacles:
        return np.zeros_like(positions)
    _, dist, n_out = nearest_obstacle(config.obstacles, positions) if nearest is None else nearest
    d_o2 = config.d_o**2
    weight = np.where(dist < 0, 1.0, (d_o2 - np.minimum(dist, config.d_o) ** 2) / d_o2)
    weight = np.where(dist < config.d_o, weight, 0.0)
    return (config.k_O * weight)[..., None] * n_out


def nearest_obstacles(core: SwarmCore) -> tuple[Array, Array, Array]:
    """:func:`~swarm_env.obstacles.nearest_obstacle` at the core's current state, once per state: f_O
    and the observation ask the same question."""
    cache = core.cache
    if cache.obstacles is None:
        cache.obstacles = nearest_obstacle(core.config.obstacles, core.positions, numba=core.use_numba)
    return cache.obstacles


def field_term(core: SwarmCore) -> Array:
    """f_P of eq. (5) at the core's current state: k_P times the field's unit gradient."""
    return core.config.k_P * core.field_direction()


def base_forces(core: SwarmCore) -> BaseModelForces:
    """The base model (eqs. 2-5) at the core's current state, computed once per state."""
    cache = core.cache
    if cache.base_forces is None:
        cfg = core.config
        pairs = core.pair_summary()
        f_F = pairs.f_F if pairs is not None else interaction_force(core.geometry, cfg.k_F, cfg.r_c)
        cache.base_forces = BaseModelForces(
            f_O=obstacle_force(cfg, core.positions, nearest_obstacles(core) if cfg.obstacles else None),
            f_F=f_F,
            f_P=field_term(core),
            obstacle_free=not cfg.obstacles,
        )
    return cache.base_forces  # type: ignore[no-any-return]
