"""The base model's inter-robot term f_F (eq. 4) linearised about the swarm's relaxed equilibrium.

1. **Equilibrium.** The grid at spacing r_c is not an equilibrium of f_F (eq. 4): the diagonal
   pairs at sqrt(2) r_c (inside r_v = 1.5 r_c) attract, so the grid contracts (nearest neighbours
   settle at about 0.88 r_c in the paper's cases). :func:`relaxed_equilibrium` runs the base model
   with no field (``SwarmCore`` with :class:`NoField`, no perturbation) until the swarm is at rest,
   then polishes the result with Newton's method on f_F(x) = 0.
2. **Stiffness.** Eq. (4) is a sum of pair forces F(x_ij) = f(r) x_ij / r on robot i, with
   x_ij = x_j - x_i, r = ||x_ij||, d = r / r_c and the scalar law (positive = attraction)

       f(r) = -k_F (1/d^2 - 1/d) e^{-d},     f'(r) = (k_F / r_c) (2/d^3 - 1/d) e^{-d}.

   Its Jacobian is J(x_ij) = f'(r) n n^T + (f(r)/r)(I - n n^T), n = x_ij / r. Linearising
   m x'' + eta x' = f_F(x) + u about the equilibrium gives m dx'' + eta dx' + K dx = u with the
   2N x 2N stiffness K = -d f_F / d x: K_ij = -J(x_ij) for each neighbour pair, K_ii = sum_j J(x_ij).
   K is symmetric and has three zero modes (two translations, one rotation) at an equilibrium.
   The neighbour set N_i is frozen: the linearisation holds while no pair crosses r_v.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.base_model import base_forces, interaction_force
from swarm_env.config import SwarmConfig, make_layout
from swarm_env.core import SwarmCore, pair_geometry
from swarm_env.fields import NoField

__all__ = [
    "Array",
    "Linearization",
    "linearize",
    "pair_force",
    "pair_force_derivative",
    "pair_stiffness",
    "relaxed_equilibrium",
]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------- pair force law
def pair_force(r: ArrayLike, k_F: float, r_c: float) -> Array:
    """Scalar pair force f(r) of eq. (4) along x_ij / r: > 0 attracts (r > r_c), < 0 repels."""
    d = np.asarray(r, dtype=np.float64) / r_c
    return -k_F * (1.0 / d**2 - 1.0 / d) * np.exp(-d)


def pair_force_derivative(r: ArrayLike, k_F: float, r_c: float) -> Array:
    """df/dr of :func:`pair_force`: (k_F / r_c)(2/d^3 - 1/d) e^{-d}; k_F / (e r_c) at r = r_c."""
    d = np.asarray(r, dtype=np.float64) / r_c
    return (k_F / r_c) * (2.0 / d**3 - 1.0 / d) * np.exp(-d)


def pair_stiffness(x_ij: ArrayLike, k_F: float, r_c: float) -> Array:
    """Jacobian of the pair force vector F(x_ij) = f(r) x_ij / r with respect to x_ij, (..., 2, 2).

    J = f'(r) n n^T + (f(r)/r)(I - n n^T): radial stiffness f'(r), transverse stiffness f(r)/r
    (negative for a compressed pair, r < r_c).
    """
    x = np.asarray(x_ij, dtype=np.float64)
    r = np.sqrt(np.einsum("...i,...i->...", x, x))
    n = x / r[..., None]
    nn = n[..., :, None] * n[..., None, :]
    radial = pair_force_derivative(r, k_F, r_c)[..., None, None]
    transverse = (pair_force(r, k_F, r_c) / r)[..., None, None]
    return radial * nn + transverse * (np.eye(2) - nn)


# ---------------------------------------------------------------------------- equilibrium and K
def _geometry_key(config: SwarmConfig) -> tuple:
    if config.layout == "random" and config.initial_positions is None:
        raise ValueError("layout='random' has no fixed nominal layout: pass initial_positions to analyse it")
    return (
        config.n_robots,
        config.layout,
        config.layout_shape,
        config.initial_positions,
        config.k_F,
        config.r_c,
        config.r_v,
    )


def _f_F(positions: Array, k_F: float, r_c: float, r_v: float) -> Array:
    return interaction_force(pair_geometry(positions[None], r_v), k_F, r_c)[0]


def _stiffness(positions: Array, k_F: float, r_c: float, r_v: float) -> Array:
    n = len(positions)
    geom = pair_geometry(positions[None], r_v)
    i, j = np.nonzero(geom.neighbours[0])
    J = pair_stiffness(positions[j] - positions[i], k_F, r_c)  # (pairs, 2, 2), d f_i / d x_j
    K4 = np.zeros((n, 2, n, 2))
    K4[i, :, j, :] = -J
    np.add.at(K4, (i, slice(None), i, slice(None)), J)  # type: ignore[arg-type]  # numpy stubs: tuple index
    K = K4.reshape(2 * n, 2 * n)
    return 0.5 * (K + K.T)  # exact symmetry (it already is, up to rounding)


@lru_cache(maxsize=32)
def _relax(key: tuple, m: float, eta: float, T_c: float, max_time: float) -> Array:
    n, layout, shape, init, k_F, r_c, r_v = key
    cfg = SwarmConfig(
        n_robots=n, layout=layout, layout_shape=shape, initial_positions=init, k_F=k_F, r_c=r_c, r_v=r_v,
        m=m, eta=eta, T_c=T_c, field="none", init_noise=0.0, u_max=None,
    )  # fmt: skip
    start = make_layout(cfg)
    # The sampled base model is only stable for a step short against the fastest mode: keep T_c
    # (the paper's 0.02 s passes) unless the stiffness at the start asks for a shorter one.
    k_max = max(float(np.abs(np.linalg.eigvalsh(_stiffness(start, k_F, r_c, r_v))).max()), 1e-300)
    dt = min(T_c, 0.5 * min(eta / k_max, math.sqrt(m / k_max)))
    core = SwarmCore(cfg.replace(T_c=dt), field=NoField())
    core.set_state(start[None], 0.0)
    f_scale = max(k_F, 1e-300)
    for _ in range(int(max_time / dt)):
        f = base_forces(core).f_F
        if np.abs(f).max() < 1e-7 * f_scale and np.abs(core.velocities).max() < 1e-7 * r_c:
            break
        core.step(f)
    x = core.positions[0].copy()
    for _ in range(20):  # Newton polish of f_F(x) = 0; lstsq takes the min-norm step (rigid modes)
        f = _f_F(x, k_F, r_c, r_v).reshape(-1)
        if np.abs(f).max() < 1e-12 * f_scale:
            break
        step = np.linalg.lstsq(_stiffness(x, k_F, r_c, r_v), f, rcond=1e-10)[0]
        x = x + step.reshape(n, 2)
    residual = np.abs(_f_F(x, k_F, r_c, r_v)).max()
    if residual > 1e-9 * f_scale:
        raise RuntimeError(f"the swarm did not settle to an equilibrium of f_F (residual force {residual:.3g} N)")
    x -= x.mean(axis=0)
    x.setflags(write=False)
    return x


def relaxed_equilibrium(config: SwarmConfig, max_time: float = 600.0) -> Array:
    """The rest state (n_robots, 2) of the base model without field from the nominal layout.

    Simulates ``SwarmCore`` (field :class:`NoField`, init_noise 0, no actuator bound; step T_c,
    shortened if the stiffness would make the sampled model unstable) until forces and velocities
    vanish, then refines with Newton's method to a residual force below 1e-12 k_F; centred on
    the centroid. Only n_robots, the layout, k_F, r_c and r_v matter for the result (m, eta and
    T_c set how the simulation gets there). Cached; the array is read-only.
    """
    return _relax(_geometry_key(config), config.m, config.eta, config.T_c, float(max_time))


@dataclass(frozen=True)
class Linearization:
    """The base model's inter-robot term linearised about an equilibrium.

    Attributes:
        positions: the equilibrium (n_robots, 2), centroid at the origin.
        K: stiffness matrix (2N, 2N), K = -d f_F / d x, coordinates ordered x_0, y_0, x_1, y_1, ...
        eigenvalues, eigenvectors: of K, ascending (eigenvectors as columns).
        rigid_modes: (2N, 3) orthonormal basis of the translations and the rotation.
        cutoff_margin: min over pairs of | ||x_ij|| - r_v |: how far the nearest pair is from
            entering or leaving a neighbourhood (the linearisation assumes none does).
    """

    config: SwarmConfig
    positions: Array
    K: Array
    eigenvalues: Array
    eigenvectors: Array
    rigid_modes: Array
    cutoff_margin: float

    @property
    def residual_force(self) -> float:
        """max |f_F| at ``positions`` (0 at an exact equilibrium)."""
        c = self.config
        return float(np.abs(_f_F(np.asarray(self.positions), c.k_F, c.r_c, c.r_v)).max())


def _rigid_modes(positions: Array) -> Array:
    n = len(positions)
    c = positions - positions.mean(axis=0)
    tx = np.tile([1.0, 0.0], n)
    ty = np.tile([0.0, 1.0], n)
    rot = np.stack([-c[:, 1], c[:, 0]], axis=1).reshape(-1)
    q, _ = np.linalg.qr(np.stack([tx, ty, rot], axis=1))
    return q


def linearize(config: SwarmConfig, positions: ArrayLike | None = None) -> Linearization:
    """Stiffness matrix K of f_F (eq. 4) about the relaxed equilibrium (or about ``positions``).

    K is computed analytically from the pair law (see the module docstring); it equals minus the
    Jacobian of :func:`swarm_env.core.interaction_force`. About a non-equilibrium ``positions``
    the rotation is not a zero mode (the pre-stress rotates with the swarm).
    """
    x = relaxed_equilibrium(config) if positions is None else np.array(positions, dtype=np.float64)
    if x.shape != (config.n_robots, 2):
        raise ValueError(f"positions must have shape ({config.n_robots}, 2), got {x.shape}")
    K = _stiffness(x, config.k_F, config.r_c, config.r_v)
    w, v = np.linalg.eigh(K)
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1)[np.triu_indices(len(x), 1)]
    return Linearization(
        config=config,
        positions=x,
        K=K,
        eigenvalues=w,
        eigenvectors=v,
        rigid_modes=_rigid_modes(x),
        cutoff_margin=float(np.abs(dist - config.r_v).min()),
    )
