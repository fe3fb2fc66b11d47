"""The CBF as the low-pass of eq. (18), and a range for its parameter gamma derived from the swarm's
deformation mode (:func:`~swarm_env.analysis.deformation.deformation_mode_tf`): the paper (section 3.3)
recommends gamma above the peak frequency of the deformation response, read off simulated frequency
responses; :func:`recommend_gamma` predicts it from the model instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.analysis.deformation import deformation_mode_tf
from swarm_env.analysis.linearization import Array
from swarm_env.config import SwarmConfig

__all__ = ["CBFLowPass", "GammaRecommendation", "cbf_lowpass", "recommend_gamma"]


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
