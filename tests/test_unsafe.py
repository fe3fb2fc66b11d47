"""The sampled condition outside its safe set and at its edges: unsafe starts (reported, fastest
recovery the box allows), degenerate pairs, float32 states, huge nominal inputs, long runs."""

import numpy as np
import pytest

from swarm_env import SwarmConfig
from swarm_env.cbf import HAVE_NUMBA, SafetyFilter
from swarm_env.core import zoh_coefficients

PATHS = [pytest.param(None, marks=pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")), False]


def _zoh(cfg):
    """One period's map (alpha, c_v, c_u, c_w) and the map to 9 interior instants of the period."""
    alpha, c_v, c_u = zoh_coefficients(cfg.m, cfg.eta, cfg.T_c)
    inner = [zoh_coefficients(cfg.m, cfg.eta, f * cfg.T_c)[1:] for f in np.arange(1, 10) / 10]
    return alpha, c_v, c_u, (1.0 - alpha) / cfg.eta, inner


def _run(cfg, policy, pos, vel, steps):
    """Two-robot swarms under ``policy(pos, vel) -> (u, report)``: the closest approach of each swarm
    at the samples and between them (exact zero-order hold), and the reports."""
    alpha, c_v, c_u, c_w, inner = _zoh(cfg)
    x, v = pos.copy(), vel.copy()
    closest = np.linalg.norm(x[:, 1] - x[:, 0], axis=-1)
    reports = []
    for _ in range(steps):
        u, rep = policy(x, v)
        reports.append(rep)
        for cv_t, cu_t in inner:
            y = x + cv_t * v + cu_t * u
            closest = np.minimum(closest, np.linalg.norm(y[:, 1] - y[:, 0], axis=-1))
        x, v = x + c_v * v + c_u * u, alpha * v + c_w * u
        closest = np.minimum(closest, np.linalg.norm(x[:, 1] - x[:, 0], axis=-1))
    return closest, reports


def _full_force(direction, u_max):
    return u_max * direction / np.abs(direction).max(axis=-1, keepdims=True)


@pytest.mark.parametrize("use_numba", PATHS)
def test_an_unsafe_start_is_reported_and_recovers_as_fast_as_the_box_allows(use_numba):
    """Issue 21's pair: 1 m apart closing at 10 m/s, pushed together at full force. The coasting segment
    enters the r_s disc (h = -0.3): unsafe from the first step. Full braking keeps 0.905 m; the filter
    asks to be back at r_s within the period (150 N of braking each) and keeps >= 0.85 m until it
    reports the pair safe again, and >= r_s from then on (it yields to the nominal input down to r_s)."""
    cfg = SwarmConfig.paper_case(1, n_robots=2)
    flt = SafetyFilter(cfg, gamma=5.0, use_numba=use_numba)
    pos = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    vel = np.array([[[5.0, 0.0], [-5.0, 0.0]]])
    push = np.array([[[200.0, 0.0], [-200.0, 0.0]]])
    u, rep = flt.filter(pos, vel, push)
    assert rep.unsafe.all() and rep.robot(0, 0)["unsafe"]
    assert u[0, 0, 0] < -100.0 and u[0, 1, 0] > 100.0  # braking, not pushing
    alpha, c_v, c_u, c_w, _ = _zoh(cfg)
    x, v = pos, vel
    recovering, closest_recovering, closest_after = True, np.inf, np.inf
    for _ in range(100):
        u, rep = flt.filter(x, v, push)
        recovering = recovering and bool(rep.unsafe.any())
        x, v = x + c_v * v + c_u * u, alpha * v + c_w * u
        d = float(np.linalg.norm(x[0, 1] - x[0, 0]))
        if recovering:
            closest_recovering = min(closest_recovering, d)
        else:
            closest_after = min(closest_after, d)
    assert closest_recovering >= 0.85
    assert closest_after >= cfg.r_s - 1e-8
    assert not recovering


def _unsafe_starts(cfg, n, rng):
    """n random two-robot states whose coasting segment enters the r_s disc by > 1 mm, speeds up to the
    velocity bound 1.01 u_max / eta."""
    tau, vmax = cfg.m / cfg.eta, 1.01 * cfg.u_max / cfg.eta
    pos, vel = np.zeros((0, 2, 2)), np.zeros((0, 2, 2))
    while len(pos) < n:
        p = rng.uniform(-2.0, 2.0, (4000, 2, 2))
        angle, speed = rng.uniform(0, 2 * np.pi, (4000, 2)), vmax * np.sqrt(rng.uniform(0, 1, (4000, 2)))
        v = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=-1)
        d, q = p[:, 1] - p[:, 0], tau * (v[:, 1] - v[:, 0])
        t = np.clip(-(d * q).sum(-1) / np.maximum((q * q).sum(-1), 1e-300), 0.0, 1.0)
        nearest = np.linalg.norm(d + t[:, None] * q, axis=-1)
        ok = (nearest < cfg.r_s - 1e-3) & (np.linalg.norm(d, axis=-1) > 0.05)
        pos, vel = np.concatenate([pos, p[ok]]), np.concatenate([vel, v[ok]])
    return pos[:n].copy(), vel[:n].copy()


@pytest.mark.parametrize("case", [1, 3])
def test_on_random_unsafe_starts_the_filter_is_as_deep_as_full_braking_within_a_centimetre(case):
    """1,000 unsafe starts, nominal inputs pushing the pair together at full force, 1 s: the filter's
    closest approach against full braking along the pair's (starting) line, both capped at r_s
    (beyond r_s the filter yields to the nominal input by design, braking does not)."""
    if not HAVE_NUMBA:
        pytest.skip("numba not installed (the numpy path is compared on the same rows elsewhere)")
    cfg = SwarmConfig.paper_case(case, n_robots=2)
    pos, vel = _unsafe_starts(cfg, 1000, np.random.default_rng(case))
    flt = SafetyFilter(cfg, gamma=5.0)
    line = pos[:, 1] - pos[:, 0]
    brake_u = np.stack([_full_force(-line, cfg.u_max), _full_force(line, cfg.u_max)], axis=1)

    def push(x, v):
        d = x[:, 1] - x[:, 0]
        return flt.filter(x, v, np.stack([_full_force(d, cfg.u_max), _full_force(-d, cfg.u_max)], axis=1))

    brake, _ = _run(cfg, lambda x, v: (brake_u, None), pos, vel, 50)
    filtered, reports = _run(cfg, push, pos, vel, 50)
    assert reports[0].unsafe.all()
    assert sum(int((r.status == 2).sum()) for r in reports) == 0  # one pair: its QP stays feasible
    deeper = np.minimum(brake, cfg.r_s) - np.minimum(filtered, cfg.r_s)
    assert np.mean(deeper <= 0.01) >= 0.998
    assert deeper.max() <= 0.015


@pytest.mark.parametrize("use_numba", PATHS)
def test_a_crossed_pair_on_one_line_is_pushed_apart(use_numba):
    """The segment [x_ij, z_ij] passes through the origin (its nearest point is ~1e-17 from it): the
    fallback normal is the pair's line, antisymmetric, so the robots are pushed apart."""
    cfg = SwarmConfig.paper_case(1, n_robots=2)
    flt = SafetyFilter(cfg, gamma=100.0, use_numba=use_numba)
    pos = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    vel = np.array([[[10.0, 0.0], [-10.0, 0.0]]])
    u, rep = flt.filter(pos, vel, np.zeros_like(pos))
    assert u[0, 0, 0] < -100.0 and u[0, 1, 0] > 100.0
    assert rep.unsafe.all()


@pytest.mark.parametrize("use_numba", PATHS)
def test_coincident_robots_are_pushed_apart_by_index_order(use_numba):
    cfg = SwarmConfig.paper_case(1, n_robots=2)
    flt = SafetyFilter(cfg, gamma=5.0, use_numba=use_numba)
    pos = np.array([[[1.0, 2.0], [1.0, 2.0]]])
    u, rep = flt.filter(pos, np.zeros_like(pos), np.zeros_like(pos))
    assert u[0, 0, 0] < 0.0 < u[0, 1, 0]
    assert np.allclose(u[0, 0], -u[0, 1])
    assert rep.unsafe.all()


def test_float32_states_are_refused_and_float32_inputs_promoted():
    """Issue 21: 20 robots of Case 3 near (50, 50) imploding, state given as float32 (a Gymnasium
    observation): refused, naming the argument; float64 works, float32 nominal inputs are promoted."""
    cfg = SwarmConfig.paper_case(3, n_robots=20)
    flt = SafetyFilter(cfg, gamma=5.0)
    angle = np.arange(20) * 2 * np.pi / 20
    pos = (50.0 + 1.4 * np.stack([np.cos(angle), np.sin(angle)], axis=-1))[None]
    push = _full_force(pos.mean(axis=1, keepdims=True) - pos, cfg.u_max)
    vel = np.zeros_like(pos)
    with pytest.raises(TypeError, match="positions must be float64, got float32"):
        flt.filter(pos.astype(np.float32), vel, push)
    with pytest.raises(TypeError, match="velocities must be float64, got float32"):
        flt.filter(pos, vel.astype(np.float32), push)
    u64, _ = flt.filter(pos, vel, push.astype(np.float32))
    assert u64.dtype == np.float64
    flt.filter(pos.tolist(), vel.astype(np.int64), push)  # lists and exact integers are fine


@pytest.mark.parametrize("condition", ["sampled", "paper"])
@pytest.mark.parametrize("use_numba", PATHS)
def test_nominal_inputs_of_any_finite_size_are_clipped_to_the_box_first(use_numba, condition):
    cfg = SwarmConfig.paper_case(1, n_robots=2)
    flt = SafetyFilter(cfg, gamma=5.0, use_numba=use_numba, condition=condition)
    pos = np.array([[[0.0, 0.0], [6.0, 0.0]]])  # far apart: free robots
    for big in (1e18, 1e150, -1e300):
        nominal = np.array([[[big, 0.0], [0.0, 3.0 * big]]])
        u, rep = flt.filter(pos, np.zeros_like(pos), nominal)
        assert np.array_equal(u[0], [[np.sign(big) * 200.0, 0.0], [0.0, np.sign(big) * 200.0]]), big
        assert (rep.status != 2).all()
        assert np.array_equal(rep.u_nominal, nominal)  # the report keeps what was asked for
    inside = np.array([[[120.0, -30.0], [0.0, 199.0]]])
    assert np.array_equal(flt.filter(pos, np.zeros_like(pos), inside)[0], inside)


@pytest.mark.parametrize("gamma", [5.0, 100.0])
def test_numpy_and_numba_give_the_same_rows_outside_the_safe_set(gamma):
    """Unsafe swarms with an obstacle (robots inside it, pairs overlapping): the same inputs, status and
    unsafe flags from the numpy builder + solver and the fused kernel."""
    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    from swarm_env import Circle

    cfg = SwarmConfig.paper_case(1, obstacles=(Circle((0.0, 0.0), 1.0),))
    rng = np.random.default_rng(7)
    pos = rng.uniform(-2.5, 2.5, (30, 20, 2))
    vel = rng.uniform(-10.0, 10.0, (30, 20, 2))
    u_nom = rng.uniform(-300.0, 300.0, (30, 20, 2))
    fused, ref = SafetyFilter(cfg, gamma=gamma), SafetyFilter(cfg, gamma=gamma, use_numba=False)
    u1, r1 = fused.filter(pos, vel, u_nom)
    u2, r2 = ref.filter(pos, vel, u_nom)
    assert np.array_equal(r1.unsafe, r2.unsafe)
    assert r1.unsafe.mean() > 0.5
    assert np.array_equal(r1.status, r2.status)
    assert np.abs(u1 - u2).max() <= 1e-9


@pytest.mark.slow
def test_a_hundred_thousand_adversarial_steps_stay_above_r_s():
    """Issue 21's drift: gamma 100, Case 1's 20 robots, each adversary for 100,000 steps: every sample
    keeps r_s - 1e-9 m (the rows' right-hand sides are lowered by the solver's tolerance, so rows that
    only keep a distance cannot leak it away) and no QP is infeasible."""
    from swarm_env.evaluation.safety import ADVERSARIES, safety_run

    cfg = SwarmConfig.paper_case(1)
    for adversary in ADVERSARIES:
        res = safety_run(cfg, 100.0, "sampled", adversary, seeds=[0, 1], steps=100_000, substeps=1)
        assert res["min_sample"] >= cfg.r_s - 1e-9, (adversary, res["min_sample"] - cfg.r_s)
        assert res["infeasible"] == 0, adversary


def test_the_paper_conditions_one_kernel_step_clips_huge_nominal_inputs_too():
    """The pipeline's one-kernel step (paper condition, numba) and the separate path agree on a
    nominal input far outside the box: both project the clipped input."""
    from swarm_env import SwarmPipeline

    cfg = SwarmConfig.paper_case(1, n_robots=2, field="none")
    one = SwarmPipeline(cfg, batch_size=1, gamma=5.0, condition="paper")
    sep = SwarmPipeline(cfg, batch_size=1, gamma=5.0, condition="paper")
    sep._paper_kernel = False
    assert one._paper_kernel == HAVE_NUMBA  # the one-kernel step is the one under test
    start = np.array([[[0.0, 0.0], [6.0, 0.0]]])
    actions = np.array([[[1e17, 0.0], [0.0, -1e17]]])
    for p in (one, sep):
        p.reset(positions=start)
    a, b = one.advance(actions), sep.advance(actions)
    assert np.array_equal(a.u_applied, b.u_applied)
    assert np.array_equal(a.u_applied[0], [[200.0, 0.0], [0.0, -200.0]])
