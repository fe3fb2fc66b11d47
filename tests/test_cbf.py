"""The CBF safety filter: exactness, agreement of the backends, transparency, safety (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from swarm_env import Circle, SwarmConfig, SwarmCore
from swarm_env.base_model import base_forces
from swarm_env.cbf import HAVE_NUMBA, SafetyFilter, cbf_rows, solve_batch


def _random_states(rng, batch, cfg, spread=0.25, vel=0.5):
    core = SwarmCore(cfg, batch_size=batch)
    core.reset(rng)
    pos = core.positions + rng.uniform(-spread, spread, core.positions.shape)
    v = rng.normal(scale=vel, size=pos.shape)
    return pos, v, core


# ----------------------------------------------------------------------------- constraint algebra
def test_lie_derivatives_match_finite_differences(rng):
    """The row b = (m / 2T_c)(L_f h + gamma h) matches d/dt h along the dynamics, by finite differences."""
    cfg = SwarmConfig(n_robots=2, field="none")
    T_c, m, eta = cfg.T_c, cfg.m, cfg.eta
    for _ in range(20):
        pos = np.array([[[0.0, 0.0], rng.uniform(-1.0, 1.0, 2) + [0.3, 0.0]]])
        vel = rng.normal(size=(1, 2, 2))
        u = rng.normal(size=(1, 2, 2)) * 5

        def h_of(p, v):
            q1, q2 = p[0, 1] - p[0, 0], v[0, 1] - v[0, 0]
            r = np.linalg.norm(q1)
            return r + q2 @ q1 / r * T_c - cfg.r_s

        dt = 1e-7
        acc = (u - eta * vel) / m
        hdot = (h_of(pos + dt * vel, vel + dt * acc) - h_of(pos - dt * vel, vel - dt * acc)) / (2 * dt)
        rows = cbf_rows(cfg, pos, vel, np.array([1.0]), obstacle_distance=0.4, include_box=False)
        # robot 0's row: n . u_0 <= (m/2T_c)(L_f h + gamma h); L_g h (u_1 - u_0) = (T_c/m) n.(u_1 - u_0)
        n0, b0 = rows.A[0, 0, 0], rows.b[0, 0, 0]
        lfh = b0 * 2 * T_c / m - 1.0 * rows.h[0, 0, 0]
        assert rows.h[0, 0, 0] == pytest.approx(h_of(pos, vel))
        assert hdot == pytest.approx(lfh + (T_c / m) * n0 @ (u[0, 1] - u[0, 0]), rel=1e-5, abs=1e-5)


def test_rows_are_unit_normals_and_box_rows_present(rng):
    cfg = SwarmConfig.paper_case(1, obstacles=(Circle((0, 3.0), 0.5),))
    pos, vel, _ = _random_states(rng, 3, cfg)
    rows = cbf_rows(cfg, pos, vel, np.full(3, 5.0), obstacle_distance=0.4)
    norms = np.linalg.norm(rows.A, axis=-1)
    assert_allclose(norms[rows.valid], 1.0)
    assert np.all(norms[~rows.valid] == 0)
    assert np.all(rows.valid[..., -4:])
    assert not np.any(rows.soft[..., -4:])
    assert np.all(rows.b[..., -4:] == cfg.u_max)


# ----------------------------------------------------------------------------- the exact solver
def _random_qps(rng, R, M):
    ang = rng.uniform(0, 2 * np.pi, (R, M))
    A = np.stack([np.cos(ang), np.sin(ang)], -1)
    b = rng.normal(loc=1.0, scale=3.0, size=(R, M))
    u_hat = rng.normal(scale=6.0, size=(R, 2))
    valid = rng.random((R, M)) < 0.8
    return A * valid[..., None], np.where(valid, b, 1.0), valid, valid.copy(), u_hat


def test_exact_solver_is_kkt_optimal(rng):
    """Check optimality directly: feasible, and u_hat - u is a nonnegative combination of active normals."""
    from scipy.optimize import nnls

    A, b, valid, soft, u_hat = _random_qps(rng, 3000, 6)
    u, status, n_active = solve_batch(A, b, valid, soft, u_hat, None, 1e4)
    checked = 0
    for r in np.nonzero(status != 2)[0]:
        lhs = A[r] @ u[r]
        assert np.all(lhs[valid[r]] <= b[r][valid[r]] + 1e-8)
        act = valid[r] & (lhs >= b[r] - 1e-7)
        if act.any():
            lam, res = nnls(A[r][act].T, u_hat[r] - u[r])
            assert res < 1e-6
        else:
            assert_allclose(u[r], u_hat[r])
        checked += 1
    assert checked > 1000


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_numba_and_numpy_paths_agree(rng):
    A, b, valid, soft, u_hat = _random_qps(rng, 5000, 7)
    u1, s1, a1 = solve_batch(A, b, valid, soft, u_hat, 4.0, 1e4, use_numba=True)
    u2, s2, a2 = solve_batch(A, b, valid, soft, u_hat, 4.0, 1e4, use_numba=False)
    assert_allclose(u1, u2, rtol=0, atol=1e-9)
    assert np.array_equal(s1, s2)
    assert (s1 == 2).sum() > 10  # infeasible problems were exercised too


def test_the_qp_clarabel_stalled_on_is_solved_by_both_backends():
    """The QP on which cvxpy + Clarabel (default settings, raw rows) returned user_limit: u = u_hat."""
    A = np.array([[-0.03967828, -0.00506301], [-0.00930922, 0.03890165], [0.0399988, -0.00030991], [0.02950963, 0.02700336]])
    b = np.array([5.63460549, 1.45192303, 4.17011469, 10.97361186])
    u_hat = np.array([-2.97480976, 2.4680103])
    norm = np.linalg.norm(A, axis=1)
    An, bn = (A / norm[:, None])[None], (b / norm)[None]
    ok = np.ones((1, 4), bool)
    u, status, _ = solve_batch(An, bn, ok, ok, u_hat[None], None, 1e4)
    assert_allclose(u[0], u_hat)
    assert status[0] == 0
    from swarm_env.cbf.cvxpy_backend import CvxpyQPSolver

    u_cp, st_cp, names = CvxpyQPSolver(1e4, None).solve(An, bn, ok, ok, u_hat[None])
    assert names == ["optimal"]
    assert_allclose(u_cp[0], u_hat, atol=1e-6)


# ----------------------------------------------------------------------------- backends agree
@pytest.mark.parametrize("condition", ["paper", "sampled"])
def test_exact_and_cvxpy_agree_on_thousands_of_states(rng, condition):
    cfg = SwarmConfig.paper_case(1)
    pos, vel, core = _random_states(rng, 150, cfg)  # 3000 robots
    core.set_state(pos, vel, time=rng.uniform(0, 8, 150))
    u_nom = base_forces(core).raw * rng.uniform(1, 30, (150, 1, 1))
    gamma = rng.uniform(0.1, 100, 150)
    exact = SafetyFilter(cfg, gamma=gamma, condition=condition)
    cvx = SafetyFilter(cfg, gamma=gamma, backend="cvxpy", on_solver_failure="report", condition=condition)  # no exact fallback
    u1, r1 = exact.filter(pos, vel, u_nom)
    u2, r2 = cvx.filter(pos, vel, u_nom)
    failed = r2.status < 0
    assert failed.sum() == 0, f"Clarabel failed on {failed.sum()} of {failed.size} QPs: {set(r2.solver_status[failed])}"
    assert np.all(np.isfinite(u2))
    assert np.array_equal(r1.feasible, r2.feasible)  # both see the same infeasible QPs ...
    feasible = r1.feasible
    assert feasible.sum() > 2000
    assert (~feasible).sum() > 20
    assert (r1.n_active > 0).sum() > 300  # many constraints bind: the comparison is not trivial
    assert np.abs(u1 - u2)[feasible].max() <= 1e-5
    assert np.abs(u1 - u2)[~feasible].max() <= 1e-4  # ... and solve the same relaxation
    assert np.array_equal(r1.status, r2.status)
    assert np.mean(r1.n_active == r2.n_active) > 0.99
    assert not r2.fallback[feasible].any()


def test_a_failed_cvxpy_solve_falls_back_to_the_exact_answer(monkeypatch, rng):
    cfg = SwarmConfig.paper_case(1)
    pos, vel, core = _random_states(rng, 2, cfg)
    u_nom = base_forces(core).raw * 20
    cvx = SafetyFilter(cfg, gamma=5.0, backend="cvxpy")
    monkeypatch.setattr(cvx._cvxpy, "_solve", lambda problem: "user_limit")  # Clarabel stopping at its iteration limit
    u, rep = cvx.filter(pos, vel, u_nom)
    u_exact, _ = SafetyFilter(cfg, gamma=5.0).filter(pos, vel, u_nom)
    assert np.all(np.isfinite(u))
    assert_allclose(u, u_exact)
    assert rep.fallback.all()
    assert set(rep.solver_status.ravel()) == {"user_limit"}


def test_report_mode_keeps_a_failed_cvxpy_solve_a_failure(monkeypatch, rng):
    """With on_solver_failure="report" the reference backend never borrows the exact solver's answer."""
    cfg = SwarmConfig.paper_case(1)
    pos, vel, core = _random_states(rng, 2, cfg)
    cvx = SafetyFilter(cfg, gamma=5.0, backend="cvxpy", on_solver_failure="report")
    monkeypatch.setattr(cvx._cvxpy, "_solve", lambda problem: "user_limit")
    u, rep = cvx.filter(pos, vel, base_forces(core).raw * 20)
    assert np.isnan(u).all()
    assert (rep.status == -1).all()
    assert not rep.feasible.any()
    assert not rep.fallback.any()
    with pytest.raises(ValueError, match="on_solver_failure"):
        SafetyFilter(cfg, backend="cvxpy", on_solver_failure="ignore")


def test_relaxation_agrees_between_backends(rng):
    cfg = SwarmConfig(n_robots=3, field="none", u_max=20.0)
    # a robot squeezed between two neighbours closing fast from opposite sides: QP infeasible with the box
    pos = np.array([[[-0.82, 0.0], [0.0, 0.0], [0.82, 0.0]]])
    vel = np.array([[[3.0, 0.0], [0.0, 0.0], [-3.0, 0.0]]])
    u_nom = np.zeros((1, 3, 2))
    flt = {"gamma": 5.0, "condition": "paper"}
    u1, r1 = SafetyFilter(cfg, **flt).filter(pos, vel, u_nom)
    u2, r2 = SafetyFilter(cfg, backend="cvxpy", on_solver_failure="report", **flt).filter(pos, vel, u_nom)
    assert not r1.feasible.all()
    assert r1.fallback.any()
    assert np.array_equal(r1.feasible, r2.feasible)
    assert_allclose(u1, u2, atol=1e-5)
    assert np.all(np.abs(u1) <= 20.0 + 1e-9)  # the box is hard, even in the relaxation
    assert np.all(np.isfinite(u1))


def test_without_box_the_filter_can_demand_any_force():
    """Why the actuator box is on by default: a fast-closing pair needs more braking than u_max allows."""
    cfg = SwarmConfig(n_robots=2, field="none", u_max=None, eta=5.0)
    pos = np.array([[[0.0, 0.0], [0.95, 0.0]]])
    vel = np.array([[[6.0, 0.0], [-6.0, 0.0]]])  # closing at 12 m/s
    u, rep = SafetyFilter(cfg, gamma=5.0, actuator_box=False, condition="paper").filter(pos, vel, np.zeros((1, 2, 2)))
    assert np.abs(u).max() > 250
    assert rep.feasible.all()  # feasible, but only with ~281 N
    u_b, rep_b = SafetyFilter(cfg.replace(u_max=200.0), gamma=5.0, condition="paper").filter(pos, vel, np.zeros((1, 2, 2)))
    assert np.abs(u_b).max() <= 200.0 + 1e-9  # the box keeps it bounded, and the report says so
    assert rep_b.fallback.all()
    assert not rep_b.feasible.any()


# ----------------------------------------------------------------------------- transparency
@given(st.integers(0, 10_000), st.floats(1.0, 20.0), st.sampled_from(["paper", "sampled"]))
def test_filter_is_transparent_where_no_constraint_is_active(seed, gamma, condition):
    rng = np.random.default_rng(seed)
    cfg = SwarmConfig.paper_case(1)
    pos, vel, core = _random_states(rng, 4, cfg, spread=0.05, vel=0.05)
    u_nom = rng.normal(scale=2.0, size=pos.shape)
    u, rep = SafetyFilter(cfg, gamma=gamma, condition=condition).filter(pos, vel, u_nom)
    free = rep.n_active == 0
    assert free.any()
    assert np.array_equal(u[free], u_nom[free])  # bit-identical, not just close
    assert np.all(rep.status[free] == 0)


def test_input_validation():
    cfg = SwarmConfig(n_robots=2)
    flt = SafetyFilter(cfg)
    z = np.zeros((1, 2, 2))
    with pytest.raises(ValueError, match="u_nominal must be finite"):
        flt.filter(z, z, np.full((1, 2, 2), np.nan))
    with pytest.raises(ValueError, match="shape"):
        flt.filter(z, z, np.zeros((1, 3, 2)))
    with pytest.raises(ValueError, match="gamma must be > 0"):
        SafetyFilter(cfg, gamma=-1.0)
    with pytest.raises(TypeError, match="gamma"):
        SafetyFilter(cfg, gamma=None)
    with pytest.raises(TypeError, match="gamma"):
        SafetyFilter(cfg, gamma="5")
    with pytest.raises(ValueError, match="backend must be one of"):
        SafetyFilter(cfg, backend="osqp")
    with pytest.raises(ValueError, match="u_max"):
        SafetyFilter(SwarmConfig(n_robots=2, u_max=None))
    with pytest.raises(ValueError, match="condition must be one of"):
        SafetyFilter(cfg, condition="continuous")
    with pytest.raises(ValueError, match="2 values but the batch has 3 swarms"):
        SafetyFilter(cfg, gamma=[1.0, 2.0]).filter(np.zeros((3, 2, 2)), np.zeros((3, 2, 2)), np.zeros((3, 2, 2)))


# ----------------------------------------------------------------------------- safety (property-based)
R_S_TOL = 1e-3  # discrete-time tolerance on r_s for gamma <= 20 (measured worst case ~6e-5, see README)


def _policy(kind, core, rng):
    pos = core.positions
    if kind == "random":
        return rng.uniform(-200, 200, pos.shape)
    if kind == "centroid":  # everyone at full force towards the centroid
        d = pos.mean(axis=1, keepdims=True) - pos
        return 200.0 * d / (np.linalg.norm(d, axis=-1, keepdims=True) + 1e-9)
    if kind == "pairs":  # every robot charges its nearest neighbour
        geom = core.geometry
        j = geom.dist.argmin(axis=-1)
        target = np.take_along_axis(pos, j[..., None].repeat(2, -1), axis=1)
        d = target - pos
        return 200.0 * d / (np.linalg.norm(d, axis=-1, keepdims=True) + 1e-9)
    return 10.0 * base_forces(core).raw  # an over-driven base model


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    gamma=st.floats(1.0, 20.0),
    kind=st.sampled_from(["random", "centroid", "pairs", "base"]),
    case=st.sampled_from([1, 2]),
)
def test_filter_keeps_safe_distance(seed, gamma, kind, case):
    """The paper's condition, Table 1's robots (eta = 20): these adversaries (not the full-force ones of
    tests/test_safety.py) get no pair closer than r_s - R_S_TOL."""
    rng = np.random.default_rng(seed)
    cfg = SwarmConfig.paper_case(case)
    core = SwarmCore(cfg, batch_size=6)
    core.reset(rng)
    core.set_state(core.positions, rng.uniform(-0.3, 0.3, core.positions.shape))
    assert core.min_distance().min() >= cfg.r_s  # a safe initial state
    flt = SafetyFilter(cfg, gamma=gamma, condition="paper")
    worst = np.inf
    for _ in range(150):
        u, _ = flt.filter(core.positions, core.velocities, _policy(kind, core, rng))
        core.step(u)
        worst = min(worst, core.min_distance().min())
    assert worst >= cfg.r_s - R_S_TOL


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    gamma=st.floats(1.0, 20.0),
    kind=st.sampled_from(["random", "centroid", "pairs", "base"]),
)
def test_low_damping_violations_are_always_reported(seed, gamma, kind):
    """eta = 5 (Case 3): under dense adversarial compression the decentralized QP (15) can be
    infeasible (the paper's own caveat: the split (12)-(13) needs L_f h + gamma h summed over a
    robot's opposite neighbours to be >= 0). The filter must then say so: a pair may get closer than
    r_s only after the filter reported an infeasible QP (fallback) in that swarm."""
    rng = np.random.default_rng(seed)
    cfg = SwarmConfig.paper_case(3)
    core = SwarmCore(cfg, batch_size=6)
    core.reset(rng)
    flt = SafetyFilter(cfg, gamma=gamma, condition="paper")
    last_fallback = np.full(6, -(10**9))
    for step in range(150):
        u, rep = flt.filter(core.positions, core.velocities, _policy(kind, core, rng))
        last_fallback[rep.fallback.any(axis=1)] = step
        core.step(u)
        violated = core.min_distance() < cfg.r_s - R_S_TOL
        # a violation needs an infeasible QP reported in that swarm within the last 1 s (50 steps)
        assert not np.any(violated & (step - last_fallback > 50))


@pytest.mark.parametrize("kind", ["centroid", "pairs"])
def test_the_same_adversary_collides_without_the_filter(kind, rng):
    cfg = SwarmConfig.paper_case(1)
    core = SwarmCore(cfg, batch_size=6)
    core.reset(rng)
    worst = np.inf
    for _ in range(150):
        core.step(_policy(kind, core, rng))
        worst = min(worst, core.min_distance().min())
    assert worst < 0.5 * cfg.r_s


def test_gamma_100_grazes_the_boundary_as_in_fig_3():
    """The paper's Fig. 3 (base model, T_f = 8 s): gamma = 5 keeps r_s, gamma = 100 dips just below it.

    gamma T_c = 2 > 1: the barrier condition holds in continuous time but the input is held for T_c, so
    the sampled h overshoots zero. Documented, not hidden: the dip is small (mm), not a collision.
    """
    from swarm_env.evaluation import Controller
    from swarm_env.evaluation.sweep import initial_positions, simulate

    cfg = SwarmConfig.paper_case(1)
    ctrls = [Controller("g5", "base", 5.0), Controller("g100", "base", 100.0)]
    pos0 = np.stack([initial_positions(cfg, 0, tr) for tr in range(4)] * 2)
    trace = simulate(cfg, [c for c in ctrls for _ in range(4)], np.full(8, 8.0), pos0, 1500)
    worst = trace.min_distance.min(axis=1)
    assert np.all(worst[:4] >= cfg.r_s - 1e-6)
    assert np.all(worst[4:] < cfg.r_s)
    assert np.all(worst[4:] > cfg.r_s - 0.01)


@pytest.mark.parametrize("condition", ["paper", "sampled"])
def test_obstacle_rows_keep_robots_off_walls(rng, condition):
    cfg = SwarmConfig(n_robots=6, layout="hexagonal", obstacles=(Circle((0.0, -3.0), 1.0),), field="none")
    core = SwarmCore(cfg, batch_size=4)
    core.reset(rng)
    flt = SafetyFilter(cfg, gamma=5.0, condition=condition)
    from swarm_env.obstacles import nearest_obstacle_points

    worst = np.inf
    for _ in range(200):
        u_nom = np.broadcast_to([0.0, -200.0], core.positions.shape)  # drive everyone into the disc
        u, _ = flt.filter(core.positions, core.velocities, u_nom)
        core.step(u)
        worst = min(worst, nearest_obstacle_points(cfg.obstacles, core.positions)[1].min())
    assert worst >= flt.obstacle_distance - R_S_TOL


# ----------------------------------------------------------------------------- fused kernel
@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("case", [1, 2, 3])
@pytest.mark.parametrize("condition", ["paper", "sampled"])
def test_fused_kernel_matches_numpy_rows_and_solver(case, condition, rng):
    """The fused numba kernel (rows + QP per robot) equals cbf_rows + the numpy solver."""
    obstacles = (Circle((0.0, 3.0), 0.5), swarm_env_segment()) if case == 2 else ()
    u_max = None if case == 3 else 200.0
    cfg = SwarmConfig.paper_case(case, obstacles=obstacles, u_max=u_max)
    pos, vel, core = _random_states(rng, 120, cfg, spread=0.3, vel=0.8)
    core.set_state(pos, vel, time=rng.uniform(0, 8, 120))
    u_nom = base_forces(core).raw * rng.uniform(1, 40, (120, 1, 1))
    gamma = rng.uniform(0.1, 100, 120)
    box = u_max is not None
    fused = SafetyFilter(cfg, gamma=gamma, actuator_box=box, condition=condition)
    ref = SafetyFilter(cfg, gamma=gamma, actuator_box=box, use_numba=False, condition=condition)
    assert fused._fused
    assert not ref._fused
    u1, r1 = fused.filter(pos, vel, u_nom)
    u2, r2 = ref.filter(pos, vel, u_nom)
    assert_allclose(u1, u2, rtol=0, atol=1e-9)
    for name in ("status", "n_active", "n_constraints", "feasible", "fallback"):
        assert np.array_equal(getattr(r1, name), getattr(r2, name)), name
    assert np.array_equal(np.isfinite(r1.min_h), np.isfinite(r2.min_h))
    fin = np.isfinite(r1.min_h)
    assert_allclose(r1.min_h[fin], r2.min_h[fin], atol=1e-12)
    assert (r1.status == 1).sum() > 100
    assert (r1.status == 2).sum() > 5


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("case", [1, 2, 3])
def test_per_swarm_pair_table_gives_the_robot_loops_bits(case, rng):
    """The paper's rows computed once per pair (robot j's row for i is robot i's row for j, negated)
    and read back in index order give exactly the robot-by-robot kernel's inputs and reports."""
    from swarm_env.cbf.fused import filter_fused

    obstacles = (Circle((0.0, 3.0), 0.5), swarm_env_segment()) if case == 2 else ()
    for u_max in (None, 200.0):
        cfg = SwarmConfig.paper_case(case, obstacles=obstacles, u_max=u_max)
        pos, vel, core = _random_states(rng, 60, cfg, spread=0.3, vel=0.8)
        pos[0, 1] = pos[0, 0]  # coincident robots
        pos[1, 1] = pos[1, 0] + [cfg.r_v, 0.0]  # a pair exactly at r_v
        core.set_state(pos, vel, time=rng.uniform(0, 8, 60))
        u_nom = base_forces(core).raw * rng.uniform(1, 40, (60, 1, 1))
        flt = SafetyFilter(cfg, gamma=1.0, actuator_box=u_max is not None, condition="paper")
        kw = {"obstacle_distance": flt.obstacle_distance, "box": flt.actuator_box, "rho": flt.relaxation_weight}
        gamma = rng.uniform(0.1, 100, 60)
        table = filter_fused(cfg, pos, vel, u_nom, gamma, pair_table=True, **kw)
        robots = filter_fused(cfg, pos, vel, u_nom, gamma, pair_table=False, **kw)
        for a, b in zip(table, robots, strict=True):
            assert np.array_equal(a, b)
        assert (table[1] == 1).sum() > 50  # constrained robots are in the comparison
    with pytest.raises(ValueError, match="pair_table"):
        filter_fused(cfg, pos, vel, u_nom, gamma, pair_table=True, condition="sampled", **kw)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_one_numba_thread_takes_the_parallel_build_with_the_same_bits(rng, monkeypatch):
    """With one numba thread the per-swarm kernel's parallel build runs at every batch size (it is the
    faster one there); its answers are the serial build's, bit for bit."""
    from swarm_env.cbf import fused

    cfg = SwarmConfig.paper_case(1, obstacles=(Circle((0.0, 3.0), 0.5),))
    pos, vel, core = _random_states(rng, 40, cfg, spread=0.3, vel=0.8)  # 800 robots: the serial build by default
    core.set_state(pos, vel, time=rng.uniform(0, 8, 40))
    u_nom = base_forces(core).raw * rng.uniform(1, 40, (40, 1, 1))
    flt = SafetyFilter(cfg, gamma=1.0, actuator_box=True, condition="paper")
    kw = {"obstacle_distance": flt.obstacle_distance, "box": True, "rho": flt.relaxation_weight}
    gamma = rng.uniform(0.1, 100, 40)
    kernels = fused._kernels()
    calls: list[int] = []
    builds = kernels["paper_swarms"]
    spies = tuple((lambda *a, k=k: (calls.append(k), builds[k](*a))[1]) for k in (0, 1))
    monkeypatch.setitem(kernels, "paper_swarms", spies)
    answers = []
    for one_thread in (False, True):
        monkeypatch.setattr(fused, "_ONE_THREAD", one_thread)
        answers.append(fused.filter_fused(cfg, pos, vel, u_nom, gamma, **kw))
    assert calls == [1, 0]  # serial build, then parallel build
    for a, b in zip(*answers, strict=True):
        assert np.array_equal(a, b)
    assert (answers[0][1] == 1).sum() > 50  # constrained robots are in the comparison
    assert (answers[0][1] == 2).sum() > 0  # and relaxed ones (infeasible QPs)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("threads", ["1", "2"])
def test_the_one_thread_switch_follows_numba_num_threads(threads):
    """Only an explicit NUMBA_NUM_THREADS=1 (what the sweep's workers set) takes the parallel build."""
    import os
    import subprocess
    import sys

    code = "from swarm_env.cbf import fused; fused._kernels(); print(fused._ONE_THREAD)"
    env = {**os.environ, "NUMBA_NUM_THREADS": threads}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == str(threads == "1")


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("u_max", [200.0, 20.0, 3.0])
def test_box_shortcut_gives_the_full_qps_bits(u_max, rng):
    """Solving without the box rows first (kept only where it provably is the same answer) changes no bit,
    also where the box binds (small u_max, nominal inputs up to 60 N): those robots take the full QP."""
    from swarm_env.cbf.fused import filter_fused

    cfg = SwarmConfig.paper_case(2, obstacles=(Circle((0.0, 3.0), 0.5),), u_max=u_max)
    pos, vel, core = _random_states(rng, 80, cfg, spread=0.3, vel=1.0)
    core.set_state(pos, vel, time=rng.uniform(0, 8, 80))
    u_nom = base_forces(core).raw * rng.uniform(0.5, 3, (80, 1, 1)) + rng.normal(0, 10, pos.shape)
    flt = SafetyFilter(cfg, gamma=1.0, actuator_box=True, condition="paper")
    kw = {"obstacle_distance": flt.obstacle_distance, "box": True, "rho": flt.relaxation_weight}
    gamma = rng.uniform(0.1, 100, 80)
    for pair_table in (True, False):
        fast = filter_fused(cfg, pos, vel, u_nom, gamma, pair_table=pair_table, **kw)
        full = filter_fused(cfg, pos, vel, u_nom, gamma, pair_table=pair_table, box_shortcut=False, **kw)
        for a, b in zip(fast, full, strict=True):
            assert np.array_equal(a, b)
    on_box = np.isclose(np.abs(fast[0]).max(-1), u_max)
    assert (fast[1] == 1).sum() > 100
    if u_max < 50:
        assert on_box.sum() > 10  # robots the shortcut had to hand to the full QP


def swarm_env_segment():
    from swarm_env import Segment

    return Segment((-6.0, -2.5), (6.0, -2.5))


@pytest.mark.parametrize("gamma", [1.0, 5.0, 20.0])
@pytest.mark.parametrize("use_numba", [None, False])
@pytest.mark.parametrize("condition", ["paper", "sampled"])
def test_corner_of_two_walls_holds(gamma, use_numba, condition):
    """Pushed diagonally into a corner, a robot is held by both walls (one row per obstacle)."""
    from swarm_env import box_walls
    from swarm_env.obstacles import nearest_obstacle_points

    if use_numba is None and not HAVE_NUMBA:
        pytest.skip("numba not installed")
    cfg = SwarmConfig(n_robots=2, field="none", obstacles=box_walls(-3, 3, -3, 3), initial_positions=((1.5, 1.5), (-1.5, -1.5)))
    core = SwarmCore(cfg)
    core.reset(np.random.default_rng(0))
    flt = SafetyFilter(cfg, gamma=gamma, use_numba=use_numba, condition=condition)
    push = np.array([[[200.0, 200.0], [-200.0, -200.0]]])
    worst = np.inf
    for _ in range(200):
        u, _ = flt.filter(core.positions, core.velocities, push)
        core.step(u)
        worst = min(worst, nearest_obstacle_points(cfg.obstacles, core.positions)[1].min())
    assert np.all(np.abs(core.positions) < 3.0)
    assert worst >= flt.obstacle_distance - R_S_TOL


@pytest.mark.parametrize("compiled", [False, True])
def test_dual_active_set_solver_matches_the_enumeration(rng, compiled):
    """The sampled condition's solver (dual active set, O(rows) per step) gives the enumeration's answer."""
    from swarm_env.cbf import qp

    if compiled and not HAVE_NUMBA:
        pytest.skip("numba not installed")
    fns = qp.compiled() if compiled else {"solve_one": qp._solve_one, "solve_one_dual": qp._solve_one_dual}
    for m in (3, 8, 23):
        A, b, valid, soft, u_hat = _random_qps(rng, 1500, m)
        for r in range(len(A)):
            args = (A[r], b[r], valid[r], soft[r], u_hat[r, 0], u_hat[r, 1], 50.0, 1e4)
            e0, e1, es = fns["solve_one"](*args)
            d0, d1, ds = fns["solve_one_dual"](*args)
            assert ds == es, (m, r)
            assert abs(d0 - e0) <= 1e-8 * (1 + abs(e0))
            assert abs(d1 - e1) <= 1e-8 * (1 + abs(e1))
