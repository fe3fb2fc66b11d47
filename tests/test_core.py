import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from swarm_env import Circle, PeriodicField, Segment, SwarmConfig, SwarmCore
from swarm_env.base_model import base_forces
from swarm_env.core import aspect_ratio, zoh_step


def _rk4_reference(x, v, u, m, eta, T, substeps=2000):
    """Fine-step RK4 of m x'' + eta x' = u with u held, as an independent reference."""
    h = T / substeps

    def deriv(x_, v_):
        return v_, (u - eta * v_) / m

    for _ in range(substeps):
        k1 = deriv(x, v)
        k2 = deriv(x + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = deriv(x + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = deriv(x + h * k3[0], v + h * k3[1])
        x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return x, v


@pytest.mark.parametrize(("m", "eta", "T"), [(1.0, 20.0, 0.02), (1.0, 5.0, 0.02), (2.5, 0.3, 0.5), (0.1, 50.0, 0.1)])
def test_zoh_step_is_exact(m, eta, T, rng):
    x, v, u = rng.normal(size=(3, 4, 5, 2)) * np.array([1.0, 2.0, 30.0])[:, None, None, None]
    x1, v1 = zoh_step(x, v, u, m, eta, T)
    xr, vr = _rk4_reference(x, v, u, m, eta, T)
    assert_allclose(x1, xr, rtol=0, atol=1e-10)
    assert_allclose(v1, vr, rtol=0, atol=1e-9)


def test_zoh_is_not_euler(rng):
    x, v, u = rng.normal(size=(3, 1, 3, 2))
    x1, v1 = zoh_step(x, v, u, 1.0, 20.0, 0.02)
    assert not np.allclose(v1, v + 0.02 * (u - 20.0 * v), atol=1e-4)


def _naive_base_model(cfg, pos, vel, t, field):
    """Per-robot loops over eqs. (2)-(5), written independently of the vectorized core."""
    n = len(pos)
    u = np.zeros((n, 2))
    for i in range(n):
        f_F = np.zeros(2)
        for j in range(n):
            if i == j:
                continue
            x_ij = pos[j] - pos[i]
            dist = np.linalg.norm(x_ij)
            if dist <= cfg.r_v:
                d = x_ij / cfg.r_c
                nd = np.linalg.norm(d)
                f_F += -cfg.k_F * (1 / nd**3 - 1 / nd**2) * np.exp(-nd) * d
        f_O = np.zeros(2)
        if cfg.obstacles:
            cands = [o.nearest_point(pos[i][None, None])[0, 0] for o in cfg.obstacles]
            p = min(cands, key=lambda q: np.linalg.norm(q - pos[i]))
            x_io = p - pos[i]
            dd = np.linalg.norm(x_io)
            if dd < cfg.d_o:
                f_O = -cfg.k_O * (cfg.d_o**2 - dd**2) / cfg.d_o**2 * x_io / dd
        g = field.gradient(pos[i][None, None], np.array([t]))[0, 0]
        f_P = cfg.k_P * g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.zeros(2)
        u[i] = f_O + f_F + f_P
    return u


def test_base_model_matches_naive_loops(rng):
    cfg = SwarmConfig(n_robots=9, obstacles=(Circle((0.0, -3.0), 1.0), Segment((-5, 2.2), (5, 2.2))), init_noise=0.3)
    core = SwarmCore(cfg, batch_size=3)
    core.reset(rng)
    core.time[:] = [1.0, 2.5, 7.0]
    u = base_forces(core).total
    for b in range(3):
        ref = _naive_base_model(cfg, core.positions[b], core.velocities[b], core.time[b], core.field)
        assert_allclose(u[b], ref, rtol=1e-12, atol=1e-12)


def test_interaction_force_shape():
    """f_F is zero at r_c, repulsive inside, attractive outside, and zero beyond r_v."""
    cfg = SwarmConfig(n_robots=2, field="none")
    core = SwarmCore(cfg)
    for sep, sign in [(1.0, 0), (0.85, -1), (1.3, +1), (1.6, 0)]:
        core.set_state([[[0.0, 0.0], [sep, 0.0]]], 0.0)
        f = base_forces(core).f_F[0]
        assert np.sign(np.round(f[0, 0], 12)) == sign, sep
        assert_allclose(f[0], -f[1])  # Newton's third law
        assert f[0, 1] == 0


def test_attraction_peaks_near_two_newtons():
    cfg = SwarmConfig(n_robots=2, field="none")
    core = SwarmCore(cfg)
    seps = np.linspace(1.0, cfg.r_v, 200)
    forces = []
    for s in seps:
        core.set_state([[[0.0, 0.0], [s, 0.0]]], 0.0)
        forces.append(base_forces(core).f_F[0, 0, 0])
    assert 1.5 < max(forces) < 2.5


def test_coincident_robots_give_no_nan():
    core = SwarmCore(SwarmConfig(n_robots=3))
    core.set_state([[[0.0, 0.0], [0.0, 0.0], [0.5, 0.0]]], 0.0, time=2.0)
    assert np.all(np.isfinite(base_forces(core).total))


def test_batch_elements_are_independent(rng):
    cfg = SwarmConfig.paper_case(1)
    core = SwarmCore(cfg, batch_size=5)
    core.reset(rng)
    single = SwarmCore(cfg, batch_size=1)
    single.set_state(core.positions[3:4], core.velocities[3:4])
    for _ in range(50):
        core.step(base_forces(core).total)
        single.step(base_forces(single).total)
    assert_allclose(core.positions[3:4], single.positions, rtol=0, atol=1e-12)


def test_partial_reset(rng):
    core = SwarmCore(SwarmConfig(), batch_size=4)
    core.reset(rng)
    for _ in range(10):
        core.step(base_forces(core).total)
    before = core.positions.copy()
    core.reset(rng, indices=[2])
    assert core.steps.tolist() == [10, 10, 0, 10]
    assert np.all(core.velocities[2] == 0)
    assert_allclose(core.positions[[0, 1, 3]], before[[0, 1, 3]])
    assert not np.allclose(core.positions[2], before[2])


def test_initial_perturbation_is_uniform_within_bound(rng):
    cfg = SwarmConfig.paper_case(1)
    core = SwarmCore(cfg, batch_size=200)
    core.reset(rng)
    from swarm_env.config import make_layout

    dev = core.positions - make_layout(cfg)
    assert np.abs(dev).max() <= 0.1
    assert np.abs(dev).max() > 0.09
    assert abs(dev.mean()) < 0.01


def test_step_validation():
    core = SwarmCore(SwarmConfig(n_robots=3))
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((1, 2, 2)))
    with pytest.raises(ValueError, match="finite"):
        core.step(np.full((1, 3, 2), np.nan))
    with pytest.raises(ValueError, match="batch_size"):
        SwarmCore(SwarmConfig(), batch_size=0)
    with pytest.raises(TypeError, match="SwarmConfig"):
        SwarmCore({"n_robots": 3})


@given(st.floats(1.0, 1e4), st.floats(-1e4, 1e4))
def test_actuator_box_clips(u_max, value):
    core = SwarmCore(SwarmConfig(n_robots=2, u_max=u_max))
    applied = core.step(np.full((1, 2, 2), value))
    assert np.all(np.abs(applied) <= u_max)
    assert_allclose(applied, np.clip(value, -u_max, u_max))


def test_metrics():
    core = SwarmCore(SwarmConfig(n_robots=3), batch_size=1)
    core.set_state([[[0.0, 0.0], [0.5, 0.0], [4.0, 2.0]]], 0.0)
    assert core.min_distance()[0] == pytest.approx(0.5)
    assert core.collisions()[0] == 1
    assert core.aspect_ratio()[0] == pytest.approx(0.5)
    assert aspect_ratio(np.array([[[0, 0], [2.0, 3.0]]]))[0] == pytest.approx(1.5)
    assert core.state().shape == (1, 3, 4)


def test_custom_field_object():
    """A duck-typed field: only value() and gradient(), no base class."""

    class Uphill:
        def value(self, positions, t):
            return positions[..., 1]

        def gradient(self, positions, t):
            g = np.zeros_like(positions)
            g[..., 1] = 1.0
            return g

    core = SwarmCore(SwarmConfig(n_robots=2, k_F=0.0), field=Uphill())
    core.set_state([[[0, 0], [3, 0]]], 0.0)
    assert_allclose(base_forces(core).f_P[0], [[0, 4.0], [0, 4.0]])
    with pytest.raises(TypeError, match="gradient"):
        core.set_field(object())
    core.set_field(PeriodicField(period=2.0))
    import swarm_env

    env = swarm_env.parallel_env(n_robots=3, field=Uphill())
    obs, _ = env.reset(seed=0)
    assert_allclose(obs["robot_0"][2:4], [0.0, 1.0])


def _edge_case_swarms(case: int, batch: int, jitter: float, rng):
    """(config, core, positions): the case's swarms jittered, swarm 0 with two coincident robots and
    swarm 1 with a pair exactly at the visible range (positions not yet set on the core)."""
    cfg = SwarmConfig.paper_case(case)
    core = SwarmCore(cfg, batch_size=batch)
    core.reset(rng)
    pos = core.positions + rng.uniform(-jitter, jitter, core.positions.shape)
    pos[0, 1] = pos[0, 0]  # coincident robots
    pos[1, 1] = pos[1, 0] + [cfg.r_v, 0.0]  # a pair exactly at the visible range
    return cfg, core, pos


@pytest.mark.parametrize("case", [1, 2])
def test_numba_pair_kernel_matches_numpy_reference(case, rng):
    from swarm_env import _accel
    from swarm_env.base_model import interaction_force
    from swarm_env.core import pair_geometry

    if not _accel.HAVE_NUMBA:
        pytest.skip("numba not installed")
    cfg, core, pos = _edge_case_swarms(case, 40, 0.6, rng)
    core.set_state(pos, 0.0)
    f_fast, md_fast, coll_fast = base_forces(core).f_F, core.min_distance(), core.collisions()
    geom = pair_geometry(pos, cfg.r_v)
    assert_allclose(f_fast, interaction_force(geom, cfg.k_F, cfg.r_c), rtol=1e-12, atol=1e-10)
    assert_allclose(md_fast, geom.dist.min(axis=(1, 2)))
    assert np.array_equal(coll_fast, (geom.dist < cfg.r_s).sum(axis=(1, 2)) // 2)
    slow = SwarmCore(cfg, batch_size=40)
    slow.use_numba = False
    slow.set_state(pos, 0.0)
    assert_allclose(base_forces(slow).total, base_forces(core).total, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("case", [1, 2, 3])
def test_default_actuator_bound_does_not_bind_in_the_paper_cases(case):
    """Backs the README's u_max note: 60 s of the base model at all 15 default frequencies."""
    from swarm_env.evaluation import DEFAULT_OMEGAS

    cfg = SwarmConfig.paper_case(case, u_max=None)
    core = SwarmCore(cfg, batch_size=15, field=PeriodicField(period=2 * np.pi / np.array(DEFAULT_OMEGAS)))
    core.reset(np.random.default_rng(0))
    largest = 0.0
    for _ in range(3000):
        u = base_forces(core).total
        largest = max(largest, float(np.abs(u).max()))
        core.step(u)
    print(f"case {case}: largest base-model input component {largest:.1f} N")
    assert largest < 0.15 * SwarmConfig().u_max  # 200 N: a margin of more than 6x


def _per_robot_pair_sums(pos, k_F, r_c, r_v, r_s):
    """The pair kernel's specification in plain Python: every robot sums the f_F terms of j = 0..N-1 in
    index order (each pair visited twice), as the kernel did before it visited each pair once."""
    import math

    B, N, _ = pos.shape
    f = np.zeros(pos.shape)
    md = np.full(B, math.inf)
    nc = np.zeros(B, dtype=np.int64)
    for b in range(B):
        for i in range(N):
            fx = fy = 0.0
            for j in range(N):
                if j == i:
                    continue
                dx = float(pos[b, j, 0] - pos[b, i, 0])
                dy = float(pos[b, j, 1] - pos[b, i, 1])
                d2 = dx * dx + dy * dy
                dist = math.sqrt(d2)
                if j > i:
                    md[b] = min(md[b], dist)
                    nc[b] += dist < r_s
                if d2 <= r_v * r_v and dist <= r_v:
                    d = max(dist, 1e-9) / r_c
                    inv = 1.0 / d
                    coef = inv * inv * (inv - 1.0) * math.exp(-d) * (-k_F / r_c)
                    fx += coef * dx
                    fy += coef * dy
            f[b, i] = fx, fy
    return f, md, nc


@pytest.mark.parametrize("case", [1, 3])
def test_pair_kernel_visits_each_pair_once_with_the_per_robot_sums_bits(case, rng):
    from swarm_env import _accel

    if not _accel.HAVE_NUMBA:
        pytest.skip("numba not installed")
    cfg, _, pos = _edge_case_swarms(case, 6, 0.5, rng)
    pos[2, 3] = pos[2, 2] + [cfg.r_s * 0.999, 0.0]  # a collision
    pos[3] = pos[3, :1] + np.arange(cfg.n_robots)[:, None] * [2 * cfg.r_v, 0.0]  # no pair in range
    got = _accel.pair_summary(pos, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s)
    want = _per_robot_pair_sums(pos, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s)
    for g, w in zip(got, want, strict=True):
        assert np.array_equal(g, w)
    assert want[2][2] >= 1 and np.all(want[0][3] == 0.0)  # the special pairs are there


@pytest.mark.parametrize("u_max", [None, 3.0])
def test_step_kernel_has_the_numpy_steps_bits(u_max, rng):
    from swarm_env import _accel

    if not _accel.HAVE_NUMBA:
        pytest.skip("numba not installed")
    cfg = SwarmConfig.paper_case(2, u_max=u_max)
    fast, ref = SwarmCore(cfg, batch_size=7), SwarmCore(cfg, batch_size=7)
    ref.use_numba = False
    for c in (fast, ref):
        c.reset(np.random.default_rng(1))
    for _ in range(5):
        u = rng.normal(0.0, 6.0, fast.positions.shape)
        assert np.array_equal(fast.step(u), ref.step(u))
        assert np.array_equal(fast.positions, ref.positions)
        assert np.array_equal(fast.velocities, ref.velocities)
    before = fast.positions.copy()
    bad = np.zeros(fast.positions.shape)
    bad[3, 2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        fast.step(bad)
    assert np.array_equal(fast.positions, before)  # a refused step leaves the state alone


@given(
    x=st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=4, max_size=4),
    t=st.floats(0.0, 1e3, allow_nan=False),
    axis=st.sampled_from([0, 1]),
)
def test_periodic_direction_kernel_has_the_numpy_bits(x, t, axis):
    from swarm_env import _accel

    if not _accel.HAVE_NUMBA:
        return
    field = PeriodicField(amplitude=[0.01, 1e-3], wavelength=[32.0, 7.5], period=[8.0, 0.63], axis=axis, phase=[0.0, 1.0])
    pos = np.array(x).reshape(2, 1, 2) * np.ones((1, 3, 1))
    pos[:, 2, axis] = 0.0  # sin(0) = 0: no direction
    times = np.array([t, 0.0])  # t = 0: sin(0) = 0 in the time factor
    got = field.unit_gradient(pos, times)
    g = field._along(pos, times)
    norm = np.sqrt(g * g)
    want = np.zeros_like(pos)
    want[..., axis] = np.where(norm > 1e-300, g / np.where(norm > 1e-300, norm, 1.0), 0.0)
    assert np.array_equal(got, want)


@given(
    n=st.integers(-3000, 3000),
    offset=st.one_of(st.floats(-1e-6, 1e-6, allow_nan=False), st.sampled_from([0.0, 5e-324, -5e-324, 1e-15, -1e-15])),
    t=st.floats(0.0, 1e3, allow_nan=False),
    amplitude=st.sampled_from([0.01, 1e-140, 1e-155, 1e-200, 1e140]),
    axis=st.sampled_from([0, 1]),
)
def test_periodic_direction_kernel_has_the_numpy_bits_near_the_fields_zeros(n, offset, t, amplitude, axis):
    """The kernel skips the sine where the sign of sin(k x) is certain: at and next to the zeros of the
    field (x a multiple of lambda / 2), far out (|k x| >= 1e6) and for amplitudes that would make g g
    underflow or overflow it must take the sine, and give the numpy path's bits everywhere."""
    from swarm_env import _accel

    if not _accel.HAVE_NUMBA:
        return
    lam = 7.5
    field = PeriodicField(amplitude=amplitude, wavelength=lam, period=[8.0, 0.63, 3.0], axis=axis, phase=[0.0, 1.0, 0.5])
    x = n * lam / 2
    xs = [x, x + offset, np.nextafter(x, np.inf), np.nextafter(x, -np.inf), x * (1 + 1e-12), 2e6 * lam + offset, -1e7 + n]
    pos = np.zeros((3, len(xs), 2))
    pos[:, :, axis] = xs
    pos[:, :, 1 - axis] = offset
    times = np.array([t, 0.0, t / 3])
    got = field.unit_gradient(pos, times)
    g = field._along(pos, times)
    norm = np.sqrt(g * g)
    want = np.zeros_like(pos)
    want[..., axis] = np.where(norm > 1e-300, g / np.where(norm > 1e-300, norm, 1.0), 0.0)
    assert np.array_equal(got, want)
    got32 = field.unit_gradient(pos.astype(np.float32), times)
    assert got32.dtype == np.float64  # float32 positions: a float64 direction, computed from them in float64
    assert np.array_equal(got32, field.unit_gradient(pos.astype(np.float32).astype(np.float64), times))
