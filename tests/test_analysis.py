import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from swarm_env import NoField, SwarmConfig, SwarmCore
from swarm_env.analysis import (
    cbf_lowpass,
    deformation_mode_tf,
    forcing_pattern,
    linearize,
    pair_force,
    pair_stiffness,
    predict_small_amplitude_response,
    recommend_gamma,
    relaxed_equilibrium,
)
from swarm_env.base_model import base_forces, interaction_force
from swarm_env.config import make_layout
from swarm_env.core import pair_geometry


def _f_F(cfg, x):
    return interaction_force(pair_geometry(x[None], cfg.r_v), cfg.k_F, cfg.r_c)[0].reshape(-1)


def _fd_stiffness(cfg, x, h=1e-6):
    """-d f_F / d x by central differences of the core's interaction_force."""
    flat = x.reshape(-1)
    K = np.empty((flat.size, flat.size))
    for k in range(flat.size):
        dx = np.zeros_like(flat)
        dx[k] = h
        K[:, k] = -(_f_F(cfg, (flat + dx).reshape(x.shape)) - _f_F(cfg, (flat - dx).reshape(x.shape))) / (2 * h)
    return K


def test_pair_law_matches_eq4():
    k_F, r_c = 40.0, 1.0
    r = np.array([0.85, 1.0, 1.2, 1.45])
    d = r / r_c
    assert_allclose(pair_force(r, k_F, r_c), -k_F * (1 / d**3 - 1 / d**2) * np.exp(-d) * d, rtol=1e-14)
    assert pair_force(1.0, k_F, r_c) == 0.0
    x = np.array([[0.3, -1.1], [1.4, 0.2]])
    h = 1e-6
    for xi in x:  # pair Jacobian vs central differences of the vector law f(r) x / r
        vec = lambda v: pair_force(np.hypot(*v), k_F, r_c) * v / np.hypot(*v)  # noqa: E731
        J = np.stack([(vec(xi + h * e) - vec(xi - h * e)) / (2 * h) for e in np.eye(2)], axis=1)
        assert_allclose(pair_stiffness(xi, k_F, r_c), J, atol=1e-8)
    assert_allclose(pair_stiffness(np.array([1.0, 0.0]), k_F, r_c), np.diag([k_F / math.e, 0.0]), atol=1e-14)


@pytest.mark.parametrize("case", [1, 2])
def test_stiffness_matches_finite_differences(case, rng):
    cfg = SwarmConfig.paper_case(case)
    lin = linearize(cfg)
    assert_allclose(lin.K, _fd_stiffness(cfg, np.asarray(lin.positions)), atol=1e-6)
    noisy = make_layout(cfg) + rng.uniform(-0.1, 0.1, size=(cfg.n_robots, 2))  # off equilibrium too
    assert_allclose(linearize(cfg, noisy).K, _fd_stiffness(cfg, noisy), atol=1e-6)


@pytest.mark.parametrize("case", [1, 2])
def test_relaxed_equilibrium_and_zero_modes(case):
    cfg = SwarmConfig.paper_case(case)
    x = relaxed_equilibrium(cfg)
    assert np.abs(_f_F(cfg, np.asarray(x))).max() < 1e-9
    dist = np.linalg.norm(x[:, None] - x[None], axis=-1)[np.triu_indices(cfg.n_robots, 1)]
    assert 0.85 < dist.min() < 0.9  # the diagonals pull the grid in from r_c = 1
    lin = linearize(cfg)
    assert_allclose(lin.K, lin.K.T, atol=0)
    w = lin.eigenvalues
    scale = np.abs(w).max()
    assert np.sum(np.abs(w) < 1e-9 * scale) == 3  # two translations and one rotation
    assert w[3] > 1e-3 * scale  # and nothing else floppy: the relaxed grid is stable
    assert np.abs(lin.K @ lin.rigid_modes).max() < 1e-9 * scale
    assert lin.cutoff_margin > 0.05  # no pair near r_v
    # About the unrelaxed grid (not an equilibrium) the rotation is no zero mode: why we relax first.
    grid = linearize(cfg, make_layout(cfg))
    assert np.abs(grid.K @ grid.rigid_modes[:, :2]).max() < 1e-9 * scale  # translations still are
    assert np.linalg.norm(grid.K @ grid.rigid_modes[:, 2]) > 1e-3 * scale


def test_relaxed_equilibrium_is_at_rest_in_the_core():
    cfg = SwarmConfig.paper_case(1).replace(field="none", init_noise=0.0)
    core = SwarmCore(cfg, field=NoField())
    core.set_state(relaxed_equilibrium(cfg)[None], 0.0)
    x0 = core.positions.copy()
    for _ in range(200):
        core.step(base_forces(core).total)
    assert np.abs(core.positions - x0).max() < 1e-10


def test_deformation_mode_reduction():
    cfg = SwarmConfig.paper_case(1)
    mode = deformation_mode_tf(cfg)
    assert mode.dc_gain < 0  # pushing the robots towards the centre line shrinks l_x
    assert_allclose(mode.mode.dc_gain, mode.dc_gain, rtol=1e-10)  # the Ritz reduction keeps the static gain
    assert_allclose(mode.frequency_response(0.0), mode.dc_gain, rtol=1e-12)
    assert mode.damping_ratio > 1  # eta = 20: overdamped, no resonance
    assert_allclose(mode.slow_corner, mode.stiffness / cfg.eta, rtol=0.05)
    assert_allclose(mode.natural_frequency, math.sqrt(mode.stiffness / cfg.m))
    assert mode.mode.peak_frequency is None
    assert_allclose(np.abs(mode.frequency_response(mode.bandwidth)), abs(mode.dc_gain) / math.sqrt(2), rtol=1e-8)
    xi = deformation_mode_tf(cfg, output="xi")
    assert xi.stiffness == mode.stiffness
    assert xi.dc_gain < 0
    with pytest.raises(ValueError, match="output"):
        deformation_mode_tf(cfg, output="lx")


def test_cbf_lowpass():
    gamma, T_c = 5.0, 0.02
    g = cbf_lowpass(gamma, T_c)
    assert_allclose(abs(g.frequency_response(1e-9)), 1 / (gamma / T_c), rtol=1e-9)
    assert g.corner_frequencies == (gamma, 1 / T_c)
    assert_allclose(np.sort(np.roots(g.den).real), [-1 / T_c, -gamma])
    for w, other in ((gamma, 1 / T_c), (1 / T_c, gamma)):  # each factor is -3 dB at its own corner
        assert_allclose(abs(g.frequency_response(w) * (1j * w + other)), 1 / (math.sqrt(2) * w), rtol=1e-12)
    hi = np.abs(g.frequency_response(np.array([1e4, 1e5])))
    assert_allclose(hi[0] / hi[1], 100.0, rtol=1e-2)  # -40 dB/decade above both corners
    assert_allclose(abs(g.normalized_frequency_response(0.0)), 1.0)
    with pytest.raises(ValueError):
        cbf_lowpass(0.0, T_c)


def test_recommend_gamma():
    rec = {case: recommend_gamma(SwarmConfig.paper_case(case)) for case in (1, 2, 3)}
    for r in rec.values():
        assert 0 < r.lower < r.upper == pytest.approx(50.0)
        assert r.corner_frequency == r.lower
        assert r.contains(r.suggested)
        assert f"{r.lower:.3g}" in r.explanation
    # eta = 20: overdamped, the corner is the slow pole ~ k_mode / eta, well below 1 rad/s.
    assert rec[1].damping_ratio > 1
    assert 0.3 < rec[1].lower < 1.0
    assert rec[2].lower < rec[1].lower  # the longer 9 x 4 swarm is softer along x
    # eta = 5 (same stiffness): less damping moves the corner up, to omega_n (zeta < 1).
    assert rec[3].damping_ratio < 1
    assert rec[3].lower == pytest.approx(rec[3].natural_frequency)
    assert rec[3].lower > rec[1].lower
    assert rec[3].natural_frequency == pytest.approx(rec[1].natural_frequency)
    with pytest.raises(ValueError, match="no gamma"):
        recommend_gamma(SwarmConfig.paper_case(3, T_c=0.4))  # 1/T_c = 2.5 rad/s < corner 3.2 rad/s


def _simulate_sinusoid(cfg, omegas, amplitude, settle=25.0, fit_time=40.0):
    """Steady-state phasor of l_x(t) = max x - min x under amplitude sin(omega t) b, fitted by least squares."""
    x_eq = np.asarray(relaxed_equilibrium(cfg))
    b = forcing_pattern(x_eq).reshape(-1, 2)
    omegas = np.asarray(omegas, dtype=np.float64)
    core = SwarmCore(cfg.replace(field="none", init_noise=0.0), batch_size=len(omegas), field=NoField())
    core.set_state(x_eq[None], 0.0)
    periods = 2 * np.pi / omegas
    n_periods = np.ceil(fit_time / periods)
    t_end = settle + (n_periods * periods).max()
    n_steps = int(np.ceil(t_end / cfg.T_c))
    t = np.empty(n_steps)
    lx = np.empty((n_steps, len(omegas)))
    for k in range(n_steps):
        core.step(base_forces(core).total + amplitude * np.sin(omegas * core.time)[:, None, None] * b)
        t[k] = core.time[0]
        lx[k] = np.ptp(core.positions[..., 0], axis=1)
    phasors = []
    for i, w in enumerate(omegas):
        sel = t > t_end - n_periods[i] * periods[i] + 1e-9  # whole periods, after the transient
        A = np.stack([np.ones(sel.sum()), np.sin(w * t[sel]), np.cos(w * t[sel])], axis=1)
        _, s, c = np.linalg.lstsq(A, lx[sel, i], rcond=None)[0]
        phasors.append(s + 1j * c)  # l_x - mean = Im(phasor e^{j omega t})
    return np.array(phasors)


@pytest.mark.parametrize("case", [1, 3])
def test_linear_prediction_matches_small_amplitude_simulation(case):
    cfg = SwarmConfig.paper_case(case)
    omegas, amplitude = np.array([0.3, 1.0, 3.0]), 0.05
    measured = _simulate_sinusoid(cfg, omegas, amplitude)
    predicted = predict_small_amplitude_response(cfg, omegas, amplitude)
    assert_allclose(np.abs(measured), predicted, rtol=0.05)  # measured: < 0.5% (case 1), < 2% (case 3)
    # Phase too, with the half-sample delay of the zero-order hold.
    h = deformation_mode_tf(cfg).frequency_response(omegas) * np.exp(-0.5j * omegas * cfg.T_c)
    assert np.abs(np.angle(measured / h, deg=True)).max() < 3.0
