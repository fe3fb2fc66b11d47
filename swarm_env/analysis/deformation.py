"""The swarm's x-deformation response to the periodic field, from the linearisation
(:mod:`~swarm_env.analysis.linearization`): the exact modal transfer function and its one-mode reduction.

1. **Forcing and output.** The periodic field (eq. 19) with the normalised gradient of eq. (5) pushes
   each robot along x with -k_P sign(x_i) sign(sin(2 pi t / T_f)) near the swarm's centre (lambda
   >> swarm size). The spatial pattern is b_i = -sign(x_i - mean x) along x (0 on the centre line);
   the time factor a(t) is the forcing amplitude per robot (N). The output is the x-extent
   l_x = max x - min x (linearised: the mean dx of the robots tied at the maximum minus that at the
   minimum, the corners of a relaxed grid) or, with ``output="xi"``, the paper's xi: the centre of
   the right half minus the centre of the left half.
2. **Transfer function.** With M = m I and damping eta I, K's eigenvectors v_k (stiffness lambda_k)
   decouple the system exactly:

       H(s) = c^T (m s^2 + eta s + K)^+ b = sum_k (c^T v_k)(v_k^T b) / (m s^2 + eta s + lambda_k),

   the rigid modes excluded (b is projected off them: net force and torque move the swarm
   rigidly and leave l_x unchanged to first order). :class:`ModalTransferFunction` holds this sum.
3. **One deformation mode.** The mode the forcing excites is its static deflection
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.analysis.linearization import Array, Linearization, linearize
from swarm_env.config import SwarmConfig

__all__ = [
    "OUTPUTS",
    "DeformationMode",
    "ModalTransferFunction",
    "SecondOrderMode",
    "deformation_mode_tf",
    "forcing_pattern",
    "predict_small_amplitude_response",
]

OUTPUTS = ("extent", "xi")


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
