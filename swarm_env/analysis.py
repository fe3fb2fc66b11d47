"""Linear analysis of swarm deformation, and a choice of the CBF parameter gamma derived from it.

The paper (section 3.3) treats the CBF as a low-pass filter (eq. 18) and recommends gamma above
the peak frequency of the swarm's deformation response, which it reads off simulated frequency
responses (about 1 rad/s). This module predicts that frequency from the model instead.

Derivation
----------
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
3. **Forcing and output.** The periodic field (eq. 19) with the normalised gradient of eq. (5) pushes
   each robot along x with -k_P sign(x_i) sign(sin(2 pi t / T_f)) near the swarm's centre (lambda
   >> swarm size). The spatial pattern is b_i = -sign(x_i - mean x) along x (0 on the centre line);
   the time factor a(t) is the forcing amplitude per robot (N). The output is the x-extent
   l_x = max x - min x (linearised: the mean dx of the robots tied at the maximum minus that at the
   minimum, the corners of a relaxed grid) or, with ``output="xi"``, the paper's xi: the centre of
   the right half minus the centre of the left half.
4. **Transfer function.** With M = m I and damping eta I, K's eigenvectors v_k (stiffness lambda_k)
   decouple the system exactly:

       H(s) = c^T (m s^2 + eta s + K)^+ b = sum_k (c^T v_k)(v_k^T b) / (m s^2 + eta s + lambda_k),

   the rigid modes excluded (b is projected off them: net force and torque move the swarm
   rigidly and leave l_x unchanged to first order). :class:`ModalTransferFunction` holds this sum.
5. **One deformation mode.** The mode the forcing excites is its static deflection
   phi = K^+ b (a Ritz vector). On it the swarm is one second-order system
   m q'' + eta q' + k_mode q = force, with k_mode = phi^T K phi / phi^T phi (a Rayleigh quotient:
   an average of the lambda_k weighted by the forcing) and the exact static gain c^T phi.
   omega_n = sqrt(k_mode / m), zeta = eta / (2 sqrt(m k_mode)). For the paper's eta = 20, m = 1
   the mode is heavily overdamped (zeta = 3.1 in Case 1, 5.4 in Case 2): its poles are real, the
   fast one near -eta/m and the slow one at about -k_mode/eta, and the response has no resonant
   peak: it is a low-pass with corner at the slow pole. That slow corner, not omega_n, is the
   swarm's characteristic frequency when zeta >= 1; for zeta < 1 it is omega_n (the two agree at
   zeta = 1). Case 1: k_mode = 10.3 N/m, omega_n = 3.2 rad/s, corner 0.53 rad/s (Case 3, eta = 5:
   zeta = 0.78, corner omega_n = 3.2 rad/s). The one-mode model keeps the static gain but
   overestimates |H| by 5-40% at 0.3-3 rad/s (the stiffer modes roll off earlier), so
   predictions use the exact sum and the one-mode model only names the frequencies.

Assumptions: small deformations about the relaxed equilibrium; f_F only (no obstacles, no f_O);
the forcing is a sinusoid on the pattern b (the paper's field is a square wave of this pattern:
its fundamental is 4/pi times the amplitude, its harmonics add to the response); no CBF
constraint active (with the CBF active, eq. (18) multiplies the response per pair, see
:class:`CBFLowPass`); continuous time (the simulator samples f_F and holds it over T_c: at
T_c = 0.02 s this changes the response by < 0.5% for eta = 20 and up to ~2% at 3 rad/s for
eta = 5, shrinking in proportion to T_c).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.base_model import base_forces, interaction_force
from swarm_env.config import SwarmConfig, make_layout
from swarm_env.core import SwarmCore, pair_geometry
from swarm_env.fields import NoField

__all__ = [
    "CBFLowPass",
    "DeformationMode",
    "GammaRecommendation",
    "Linearization",
    "ModalTransferFunction",
    "cbf_lowpass",
    "deformation_mode_tf",
    "forcing_pattern",
    "linearize",
    "pair_force",
    "pair_stiffness",
    "predict_small_amplitude_response",
    "recommend_gamma",
    "relaxed_equilibrium",
]

Array = NDArray[np.float64]
OUTPUTS = ("extent", "xi")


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


# ---------------------------------------------------------------------------- transfer functions
@dataclass(frozen=True)
class SecondOrderMode:
    """G(s) = gain / (m s^2 + eta s + stiffness): one mode of the swarm (num/den as numpy.polyval)."""

    m: float
    eta: float
    stiffness: float
    gain: float

    @property
    def num(self) -> Array:
        return np.array([self.gain])

    @property
    def den(self) -> Array:
        return np.array([self.m, self.eta, self.stiffness])

    @property
    def natural_frequency(self) -> float:
        """omega_n = sqrt(k_mode / m) (rad/s)."""
        return math.sqrt(self.stiffness / self.m)

    @property
    def damping_ratio(self) -> float:
        """zeta = eta / (2 sqrt(m k_mode)); > 1 means two real poles and no resonant peak."""
        return self.eta / (2.0 * math.sqrt(self.m * self.stiffness))

    @property
    def poles(self) -> Array:
        """The two poles (complex array), slow first."""
        p = np.roots(self.den).astype(complex)
        return p[np.argsort(np.abs(p))]

    @property
    def slow_corner(self) -> float:
        """|slow pole| = (eta - sqrt(eta^2 - 4 m k)) / 2m ~ k/eta when overdamped; omega_n otherwise."""
        disc = self.eta**2 - 4.0 * self.m * self.stiffness
        if disc <= 0:
            return self.natural_frequency
        return 2.0 * self.stiffness / (self.eta + math.sqrt(disc))  # stable form of the small root

    @property
    def fast_corner(self) -> float:
        """|fast pole| ~ eta/m when overdamped; omega_n otherwise."""
        return self.stiffness / (self.m * self.slow_corner)

    @property
    def peak_frequency(self) -> float | None:
        """Resonant peak omega_n sqrt(1 - 2 zeta^2) if zeta < 1/sqrt(2), else None (no peak)."""
        z = self.damping_ratio
        return self.natural_frequency * math.sqrt(1.0 - 2.0 * z * z) if z < 1.0 / math.sqrt(2.0) else None

    @property
    def characteristic_frequency(self) -> float:
        """The slow-pole corner when overdamped (zeta >= 1), omega_n when underdamped."""
        return self.slow_corner

    @property
    def dc_gain(self) -> float:
        return self.gain / self.stiffness

    def frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """G(j omega), complex."""
        s = 1j * np.asarray(omega, dtype=np.float64)
        return self.gain / (self.m * s * s + self.eta * s + self.stiffness)


@dataclass(frozen=True)
class ModalTransferFunction:
    """H(s) = sum_k residues[k] / (m s^2 + eta s + stiffness[k]): the exact linear response."""

    m: float
    eta: float
    stiffness: Array
    residues: Array

    @property
    def dc_gain(self) -> float:
        return float(np.sum(self.residues / self.stiffness))

    @property
    def poles(self) -> NDArray[np.complex128]:
        """All 2 x (number of modes) poles."""
        disc = np.sqrt((self.eta**2 - 4 * self.m * self.stiffness).astype(complex))
        return np.concatenate([(-self.eta + disc) / (2 * self.m), (-self.eta - disc) / (2 * self.m)])

    def modes(self) -> list[SecondOrderMode]:
        """Each term as a :class:`SecondOrderMode`."""
        pairs = zip(self.stiffness, self.residues, strict=True)
        return [SecondOrderMode(self.m, self.eta, float(k), float(r)) for k, r in pairs]

    def frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """H(j omega), complex, same shape as ``omega``."""
        s = 1j * np.asarray(omega, dtype=np.float64)[..., None]
        return np.sum(self.residues / (self.m * s * s + self.eta * s + self.stiffness), axis=-1)

    def bandwidth(self) -> float:
        """The -3 dB frequency: the highest omega with |H(j omega)| >= |H(0)| / sqrt(2) (rad/s)."""
        from scipy.optimize import brentq

        target = abs(self.dc_gain) / math.sqrt(2.0)
        grid = np.geomspace(1e-4, 1e4, 801)
        above = np.nonzero(np.abs(self.frequency_response(grid)) >= target)[0]
        k = int(above[-1])
        if k == len(grid) - 1:
            return math.inf
        return float(brentq(lambda w: abs(self.frequency_response(w)) - target, grid[k], grid[k + 1], xtol=1e-12))


@dataclass(frozen=True)
class DeformationMode:
    """The swarm's x-deformation response to the forcing pattern b (see the module docstring).

    Attributes:
        linearization: the :class:`Linearization` it comes from.
        output: "extent" (l_x = max x - min x) or "xi" (right-half centre minus left-half centre).
        forcing: b (2N,), the pattern per unit amplitude (1 N on each off-centre robot).
        readout: c (2N,), the output as c^T dx.
        shape: phi = K^+ b (2N,), the static deflection (m per N of amplitude).
        transfer: the exact modal sum (:class:`ModalTransferFunction`).
        mode: the one-mode reduction on phi (:class:`SecondOrderMode`), same static gain.
        dominant_eigenvalue: the eigenvalue of K whose term contributes most to the static gain.

    The gain is negative: positive forcing (b pushes robots towards the centre line) shrinks l_x.
    ``natural_frequency`` = sqrt(k_mode / m), ``damping_ratio``, ``slow_corner`` (~ k_mode / eta
    for the overdamped paper cases) and ``characteristic_frequency`` (the slow corner if zeta >= 1,
    else omega_n) describe the one-mode reduction; ``bandwidth`` is the -3 dB frequency of the
    exact sum. ``frequency_response(omega)`` is the exact sum.
    """

    linearization: Linearization
    output: str
    forcing: Array
    readout: Array
    shape: Array
    transfer: ModalTransferFunction
    mode: SecondOrderMode
    dominant_eigenvalue: float

    @property
    def stiffness(self) -> float:
        """k_mode = phi^T K phi / phi^T phi (N/m)."""
        return self.mode.stiffness

    @property
    def natural_frequency(self) -> float:
        return self.mode.natural_frequency

    @property
    def damping_ratio(self) -> float:
        return self.mode.damping_ratio

    @property
    def slow_corner(self) -> float:
        return self.mode.slow_corner

    @property
    def characteristic_frequency(self) -> float:
        return self.mode.characteristic_frequency

    @property
    def dc_gain(self) -> float:
        """Static output change per newton of forcing amplitude (m/N), = c^T phi."""
        return self.transfer.dc_gain

    @cached_property
    def bandwidth(self) -> float:
        return self.transfer.bandwidth()

    def frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """Complex gain (m/N) from the forcing amplitude to the output, exact linear model."""
        return self.transfer.frequency_response(omega)


def forcing_pattern(positions: ArrayLike, tol: float = 1e-6) -> Array:
    """b (2N,): b_i = -sign(x_i - mean x) along x, 0 along y and for |x_i - mean x| <= tol.

    The pattern of the periodic field (eq. 19) with the normalised gradient (eq. 5) near the
    swarm's centre, per unit amplitude.
    """
    x = np.asarray(positions, dtype=np.float64)
    rel = x[:, 0] - x[:, 0].mean()
    b = np.zeros_like(x)
    b[:, 0] = -np.where(np.abs(rel) > tol, np.sign(rel), 0.0)
    return b.reshape(-1)


def _readout(positions: Array, output: str, tol: float) -> Array:
    x = positions[:, 0] - positions[:, 0].mean()
    c = np.zeros_like(positions)
    if output == "extent":  # d(max - min): the robots tied at each extreme share the derivative
        top, bottom = x >= x.max() - tol, x <= x.min() + tol
        c[top, 0] += 1.0 / top.sum()
        c[bottom, 0] -= 1.0 / bottom.sum()
    else:  # xi: centre of the right half minus centre of the left half
        right, left = x > tol, x < -tol
        c[right, 0] += 1.0 / right.sum()
        c[left, 0] -= 1.0 / left.sum()
    return c.reshape(-1)


def deformation_mode_tf(config: SwarmConfig, output: str = "extent") -> DeformationMode:
    """Transfer function of the x-deformation mode, from forcing amplitude (N) to output (m).

    Linearises f_F about the relaxed equilibrium (:func:`linearize`), forces it with the pattern
    b_i = -sign(x_i) along x (:func:`forcing_pattern`) and reads out the x-extent l_x
    (``output="extent"``) or the paper's xi (``output="xi"``). No CBF, no field, no obstacles.
    Returns a :class:`DeformationMode` with the exact modal transfer function and its one-mode
    reduction (natural frequency, damping ratio, slow corner: see the module docstring).
    """
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
    lin = linearize(config)
    tol = 1e-6 * config.r_c
    b = forcing_pattern(lin.positions, tol)
    R = lin.rigid_modes
    b = b - R @ (R.T @ b)  # net force / torque move the swarm rigidly: no deformation
    c = _readout(np.asarray(lin.positions), output, tol)
    w, v = lin.eigenvalues, lin.eigenvectors
    scale = max(abs(w).max(), 1e-300)
    floppy = np.abs(w) < 1e-8 * scale
    participation = (v.T @ c) * (v.T @ b)
    if np.any(participation[floppy] ** 2 > 1e-16 * (c @ c) * (b @ b)):
        raise ValueError(
            f"the layout has {int(floppy.sum()) - 3} zero-stiffness deformation mode(s) that the forcing "
            "excites: the linear response is unbounded (a floppy mechanism; more neighbours within r_v needed)"
        )
    if np.any(w[~floppy] < 0):
        raise ValueError(f"the equilibrium is unstable (K has eigenvalue {w.min():.3g} < 0)")
    keep = ~floppy & (np.abs(participation) > 1e-14 * np.abs(participation).max())
    lam, res = w[keep], participation[keep]
    phi = v[:, ~floppy] @ ((v[:, ~floppy].T @ b) / w[~floppy])
    k_mode = float(phi @ lin.K @ phi / (phi @ phi))
    gain = float((c @ phi) * (phi @ b) / (phi @ phi))  # (c^T psi)(psi^T b), psi = phi/|phi|: gain/k_mode = c^T phi
    dominant = float(lam[np.argmax(np.abs(res / lam))])
    return DeformationMode(
        linearization=lin,
        output=output,
        forcing=b,
        readout=c,
        shape=phi,
        transfer=ModalTransferFunction(config.m, config.eta, lam, res),
        mode=SecondOrderMode(config.m, config.eta, k_mode, gain),
        dominant_eigenvalue=dominant,
    )


def predict_small_amplitude_response(
    config: SwarmConfig, omega: ArrayLike, amplitude: float, output: str = "extent"
) -> float | Array:
    """Linear prediction of the amplitude (m) of the x-extent oscillation under sinusoidal forcing.

    The forcing is amplitude * sin(omega t) newtons on each robot along x, with the sign pattern
    b_i = -sign(x_i) (towards the centre line for a positive amplitude; robots on the centre line
    unforced), no field, no CBF. The result is |H(j omega)| * amplitude with H from
    :func:`deformation_mode_tf` (exact linear model, all modes): the half peak-to-peak of
    l_x(t) in steady state, valid while the deformation is small against the spacing. For the
    paper's square-wave field of height k_P, the fundamental has amplitude 4 k_P / pi.
    """
    h = deformation_mode_tf(config, output).frequency_response(omega)
    out = np.abs(h) * abs(float(amplitude))
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------- CBF and gamma
@dataclass(frozen=True)
class CBFLowPass:
    """Eq. (18): G_cbf(s) = 1 / ((s + 1/T_c)(s + gamma)), the pair dynamics with the CBF active.

    A second-order low-pass with real poles -1/T_c and -gamma; static gain T_c / gamma. Use
    ``normalized_frequency_response`` (static gain 1) to read it as a filter on the swarm response.
    """

    gamma: float
    T_c: float

    def __post_init__(self) -> None:
        if not (self.gamma > 0 and self.T_c > 0 and math.isfinite(self.gamma) and math.isfinite(self.T_c)):
            raise ValueError(f"gamma and T_c must be finite and > 0, got gamma={self.gamma!r}, T_c={self.T_c!r}")

    @property
    def num(self) -> Array:
        return np.array([1.0])

    @property
    def den(self) -> Array:
        return np.array([1.0, self.gamma + 1.0 / self.T_c, self.gamma / self.T_c])

    @property
    def corner_frequencies(self) -> tuple[float, float]:
        """(gamma, 1/T_c), ascending (rad/s)."""
        a, b = self.gamma, 1.0 / self.T_c
        return (min(a, b), max(a, b))

    @property
    def dc_gain(self) -> float:
        return self.T_c / self.gamma

    def frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        s = 1j * np.asarray(omega, dtype=np.float64)
        return np.asarray(1.0 / ((s + 1.0 / self.T_c) * (s + self.gamma)), dtype=np.complex128)

    def normalized_frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        return self.frequency_response(omega) / self.dc_gain


def cbf_lowpass(gamma: float, T_c: float) -> CBFLowPass:
    """The CBF low-pass (eq. 18) for parameter gamma and control period T_c."""
    return CBFLowPass(float(gamma), float(T_c))


@dataclass(frozen=True)
class GammaRecommendation:
    """A range for the CBF parameter: lower < gamma < upper (rad/s = 1/s).

    Attributes:
        lower: the swarm's characteristic deformation frequency (the CBF corner gamma must lie
            above it so the low-pass (18) leaves the deformation band alone).
        upper: 1/T_c (the discrete-time barrier needs gamma T_c < 1).
        corner_frequency: predicted corner of the deformation mode (= lower).
        natural_frequency, damping_ratio: of the one-mode reduction.
        bandwidth: -3 dB frequency of the exact linear response.
        explanation: the reasoning, with the numbers.
    """

    lower: float
    upper: float
    corner_frequency: float
    natural_frequency: float
    damping_ratio: float
    bandwidth: float
    explanation: str

    @property
    def suggested(self) -> float:
        """The geometric middle of the range, sqrt(lower * upper)."""
        return math.sqrt(self.lower * self.upper)

    def contains(self, gamma: float) -> bool:
        return self.lower < gamma < self.upper


def recommend_gamma(config: SwarmConfig) -> GammaRecommendation:
    """Range of gamma for which the CBF neither cuts the swarm's deformation band nor goes unstable.

    Lower bound: the characteristic frequency of the x-deformation mode
    (:func:`deformation_mode_tf`): the slow-pole corner ~ k_mode/eta when the mode is overdamped
    (the paper's eta = 20), omega_n = sqrt(k_mode/m) when underdamped. This is the model-based
    form of the paper's rule "gamma above the peak frequency". Upper bound: 1/T_c. Raises
    ValueError if lower >= upper.

    Caveat (measured, docs/reproduction.md): the bound is *necessary, not sufficient* for the
    paper's literal forcing. Eq. (5)'s normalised gradient makes f_P a +-k_P square wave, a large
    nonlinear excitation, and the CBF acts on approach speed rather than as the linear low-pass of
    eq. (18). In the sweeps, rho_Tf stays within ~10 % of the no-CBF curve only from gamma ~ 5
    (Cases 1, 2; the lower bound here is 0.53 and 0.17) and gamma ~ 10 (Case 3; bound 3.2). Use the
    recommendation as a first guess and confirm it with ``frequency_sweep``.
    """
    mode = deformation_mode_tf(config)
    lower, upper = mode.characteristic_frequency, 1.0 / config.T_c
    z = mode.damping_ratio
    if z >= 1:
        kind = (
            f"overdamped (zeta = {z:.2f}): real poles at -{mode.slow_corner:.3g} and "
            f"-{mode.mode.fast_corner:.3g} rad/s, no resonant peak; the corner is the slow pole, "
            f"about k_mode/eta = {mode.stiffness / config.eta:.3g} rad/s"
        )
    else:
        peak = mode.mode.peak_frequency
        kind = f"underdamped (zeta = {z:.2f}), corner at omega_n" + (
            f", resonant peak at {peak:.3g} rad/s" if peak is not None else ""
        )
    text = (
        f"Deformation mode along x: k_mode = {mode.stiffness:.3g} N/m, omega_n = sqrt(k_mode/m) = "
        f"{mode.natural_frequency:.3g} rad/s, {kind}. Exact linear -3 dB bandwidth {mode.bandwidth:.3g} rad/s. "
        f"The CBF acts as the low-pass (18) with corners gamma and 1/T_c = {upper:.3g} rad/s: gamma must exceed "
        f"the deformation corner {lower:.3g} rad/s to leave the deformation band unfiltered, and stay below "
        f"1/T_c so that gamma T_c < 1 (the sampled barrier does not overshoot). Range: "
        f"{lower:.3g} < gamma < {upper:.3g}."
    )
    if not lower < upper:
        raise ValueError(
            f"no gamma satisfies both bounds: the deformation corner {lower:.3g} rad/s is not below "
            f"1/T_c = {upper:.3g} rad/s (shorten the control period T_c = {config.T_c} s)"
        )
    return GammaRecommendation(
        lower=lower,
        upper=upper,
        corner_frequency=lower,
        natural_frequency=mode.natural_frequency,
        damping_ratio=z,
        bandwidth=mode.bandwidth,
        explanation=text,
    )
