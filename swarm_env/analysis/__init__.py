"""Linear analysis of swarm deformation, and a choice of the CBF parameter gamma derived from it.

The paper (section 3.3) treats the CBF as a low-pass filter (eq. 18) and recommends gamma above
the peak frequency of the swarm's deformation response, which it reads off simulated frequency
responses (about 1 rad/s). This package predicts that frequency from the model instead, in three
steps, one module each:

* :mod:`~swarm_env.analysis.linearization`: the relaxed equilibrium of the base model and the
  stiffness matrix K of its inter-robot term f_F (eq. 4) about it;
* :mod:`~swarm_env.analysis.deformation`: the x-deformation mode the periodic field excites, as
  the exact modal transfer function and its one-mode reduction (natural frequency, damping ratio,
  corner);
* :mod:`~swarm_env.analysis.gamma`: the CBF low-pass (eq. 18) and the range of gamma between the
  deformation corner and 1/T_c.

Assumptions: small deformations about the relaxed equilibrium; f_F only (no obstacles, no f_O);
the forcing is a sinusoid on the pattern b (the paper's field is a square wave of this pattern:
its fundamental is 4/pi times the amplitude, its harmonics add to the response); no CBF
constraint active (with the CBF active, eq. (18) multiplies the response per pair, see
:class:`CBFLowPass`); continuous time (the simulator samples f_F and holds it over T_c: at
T_c = 0.02 s this changes the response by < 0.5% for eta = 20 and up to ~2% at 3 rad/s for
eta = 5, shrinking in proportion to T_c).
"""

from swarm_env.analysis.deformation import (
    OUTPUTS,
    DeformationMode,
    ModalTransferFunction,
    SecondOrderMode,
    deformation_mode_tf,
    forcing_pattern,
    predict_small_amplitude_response,
)
from swarm_env.analysis.gamma import CBFLowPass, GammaRecommendation, cbf_lowpass, recommend_gamma
from swarm_env.analysis.linearization import (
    Array,
    Linearization,
    linearize,
    pair_force,
    pair_force_derivative,
    pair_stiffness,
    relaxed_equilibrium,
)

__all__ = [
    "OUTPUTS",
    "Array",
    "CBFLowPass",
    "DeformationMode",
    "GammaRecommendation",
    "Linearization",
    "ModalTransferFunction",
    "SecondOrderMode",
    "cbf_lowpass",
    "deformation_mode_tf",
    "forcing_pattern",
    "linearize",
    "pair_force",
    "pair_force_derivative",
    "pair_stiffness",
    "predict_small_amplitude_response",
    "recommend_gamma",
    "relaxed_equilibrium",
]
