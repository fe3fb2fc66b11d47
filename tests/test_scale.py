"""Large swarms: the neighbour-list path gives what the dense path gives, and holds no (batch, N, N) array."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarm_env.neighbours as nbm
from swarm_env import SwarmConfig, SwarmCore, SwarmPipeline, _accel
from swarm_env.cbf.filter import SafetyFilter
from swarm_env.config import make_layout
from swarm_env.neighbours import neighbour_pairs
from swarm_env.tasks import PeriodicTask
from swarm_env.tasks.observations import local_observations

needs_numba = pytest.mark.skipif(not _accel.HAVE_NUMBA, reason="bitwise equality is between the two numba kernels")


def _state(n: int, seed: int, noise: float = 0.2, spread: float = 1.0):
    cfg = SwarmConfig.paper_case(1, n_robots=n, layout="hexagonal", init_noise=noise)
    rng = np.random.default_rng(seed)
    core = SwarmCore(cfg, batch_size=2)
    core.reset(rng)
    core.set_state(core.positions * spread, rng.normal(0.0, 1.0, core.positions.shape))
    return cfg, core, rng


@pytest.fixture
def dense(monkeypatch):
    """Force the dense path whatever the swarm size (the sparse one is forced with SPARSE_MIN_ROBOTS = 2)."""

    def force(on: bool) -> None:
        monkeypatch.setattr(nbm, "SPARSE_MIN_ROBOTS", 10**9 if on else 2)

    return force


def test_neighbour_pairs_lists_every_pair_within_the_radius_once():
    cfg, core, _ = _state(150, 0)
    nb = neighbour_pairs(core.positions, cfg.r_v)
    d = np.linalg.norm(core.positions[:, :, None] - core.positions[:, None], axis=-1)
    want = {(b, i, j) for b, i, j in zip(*np.nonzero(d <= cfg.r_v)) if i < j}
    got = set(zip(nb.pair_b.tolist(), nb.pair_i.tolist(), nb.pair_j.tolist()))
    assert want <= got  # every pair within r_v (the list may add a few at the padded boundary)
    assert all(d[b, i, j] <= cfg.r_v * (1 + 1e-6) for b, i, j in got)
    assert len(got) == len(nb.pair_b)  # each pair once
    for r in range(0, 2 * 150, 37):  # each robot's neighbours in ascending order, both directions
        row = nb.nbr[nb.ptr[r] : nb.ptr[r + 1]]
        assert np.all(np.diff(row) > 0)


@needs_numba
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(30, 400),
    seed=st.integers(0, 10**6),
    noise=st.sampled_from([0.0, 0.05, 0.3]),
    spread=st.sampled_from([1.0, 3.0]),
)
def test_pair_kernels_are_bit_identical(n, seed, noise, spread):
    """f_F, minimum distance and collisions: the neighbour list gives the dense kernel's numbers to the
    bit, also when no pair is within r_v (spread 3: the nearest pair must still be found)."""
    cfg, core, _ = _state(n, seed, noise, spread)
    want = _accel.pair_summary(core.positions, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s)
    got = _accel.pair_summary_sparse(core.positions, neighbour_pairs(core.positions, cfg.r_v), cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s)
    for w, g in zip(want, got):
        np.testing.assert_array_equal(g, w)


def test_pair_kernels_without_numba_agree_to_round_off():
    cfg, core, _ = _state(300, 3)
    nb = neighbour_pairs(core.positions, cfg.r_v)
    ref = _accel.pair_summary_sparse(core.positions, nb, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s, numba=True)
    np_ = _accel.pair_summary_sparse(core.positions, nb, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s, numba=False)
    np.testing.assert_allclose(np_[0], ref[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np_[1], ref[1])
    np.testing.assert_array_equal(np_[2], ref[2])


@needs_numba
@pytest.mark.parametrize(("condition", "gamma"), [("paper", 5.0), ("paper", 0.5), ("sampled", 50.0)])
def test_cbf_solutions_are_bit_identical(condition, gamma, dense):
    cfg, core, rng = _state(600, 7, noise=0.1)
    u = rng.uniform(-200.0, 200.0, core.positions.shape)
    flt = SafetyFilter(cfg, gamma=gamma, condition=condition)
    extent = np.ptp(core.positions, axis=1).max()
    assert flt.row_radius(core.velocities, np.full(2, gamma)) < extent  # the sparse path really runs
    dense(True)
    u_d, rep_d = flt.filter(core.positions, core.velocities, u)
    dense(False)
    u_s, rep_s = flt.filter(core.positions, core.velocities, u)
    np.testing.assert_array_equal(u_s, u_d)
    for name in ("n_active", "n_constraints", "min_h", "status"):
        np.testing.assert_array_equal(getattr(rep_s, name), getattr(rep_d, name))


@pytest.mark.parametrize("noise", [0.0, 0.2])
def test_observations_are_bit_identical(noise, dense):
    """K nearest within r_v, nearest first, ties by index (an unperturbed lattice is all ties)."""
    _, core, _ = _state(300, 11, noise=noise)
    dense(True)
    core.cache.clear()
    want = local_observations(core)
    dense(False)
    core.cache.clear()
    got = local_observations(core)
    np.testing.assert_array_equal(got, want)


def test_pipeline_steps_the_same_trajectory_and_rewards_and_holds_no_dense_array(dense):
    """Base model + CBF + observations + rewards + infos through the pipeline, both paths, 5 steps."""
    cfg = SwarmConfig.paper_case(1, n_robots=300, layout="hexagonal")
    out = {}
    for on in (True, False):
        dense(on)
        pipe = SwarmPipeline(cfg, PeriodicTask(), batch_size=2, gamma=np.array([5.0, 1.0]), condition="paper")
        obs, _ = pipe.reset(seed=4)
        record = [obs]
        for _ in range(5):
            obs, rew, term, trunc, info = pipe.step(np.zeros((2, cfg.n_robots, 2)))
            record += [obs, rew, pipe.core.positions.copy(), info.swarm["fragmented"]]
        out[on] = (record, set(pipe.core.cache))
    (rec_d, _), (rec_s, keys_s) = out[True], out[False]
    for k, (a, b) in enumerate(zip(rec_d, rec_s)):
        if k % 4 == 2:  # rewards: the same terms summed in another order
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
        elif _accel.HAVE_NUMBA:
            np.testing.assert_array_equal(b, a)
        else:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    assert "geometry" not in keys_s  # no (batch, N, N) pair geometry on the sparse path
    assert "neighbours" in keys_s


def test_cores_choose_the_path_from_the_swarm_size():
    small = SwarmCore(SwarmConfig.paper_case(1), batch_size=4)
    large = SwarmCore(SwarmConfig.paper_case(1, n_robots=nbm.SPARSE_MIN_ROBOTS, layout="hexagonal"))
    assert not small.sparse
    assert large.sparse


@pytest.mark.parametrize("n", [1000, 12345])
def test_layouts_scale_to_any_number_of_robots(n):
    for layout in ("hexagonal", "random"):
        cfg = SwarmConfig(n_robots=n, layout=layout)
        pos = make_layout(cfg, np.random.default_rng(0))
        assert pos.shape == (n, 2)
        nb = neighbour_pairs(pos[None], 0.999 * cfg.r_c)
        assert len(nb.pair_b) == 0, f"{layout}: robots closer than r_c"


@needs_numba
def test_the_verlet_list_is_reused_while_it_is_safe_and_rebuilt_after_a_jump():
    cfg, core, rng = _state(400, 5)
    builds = 0
    for step in range(40):
        moved = core.positions + rng.normal(0.0, 0.01, core.positions.shape)  # ~1 cm per step
        if step == 30:
            moved[0, :200] += 5.0  # half of swarm 0 jumps: pairs far apart become near
        core.set_state(moved, core.velocities)
        before = core._verlet._listed
        got = core.pair_summary()
        builds += core._verlet._listed is not before
        want = _accel.pair_summary(core.positions, cfg.k_F, cfg.r_c, cfg.r_v, cfg.r_s - 1e-8)
        for w, g in zip(want, got):
            np.testing.assert_array_equal(g, w)
        assert core.neighbours.radius >= cfg.r_v
    assert 2 <= builds <= 10  # reused for most steps, rebuilt at the jump


def test_the_sweeps_fragmented_flag_is_the_same_on_both_paths(dense):
    """The union of the r_v graphs over the window, from the (batch, N, N) mask or from the neighbour
    list: the same flags (a stretched and a torn swarm)."""
    from swarm_env.evaluation.sweep import initial_positions, simulate
    from swarm_env.policies import resolve_controllers

    cfg = SwarmConfig.paper_case(3, n_robots=300, layout="rectangle")
    ctrls = resolve_controllers({"none": {"gamma": None}}) * 2
    pos0 = np.stack([initial_positions(cfg, 0, 0)] * 2)
    pos0[1, :150] -= 40.0  # swarm 1: two halves 40 m apart, never within r_v
    steps = 50
    checks = np.zeros((2, steps + 1), dtype=bool)
    checks[:, ::10] = True
    flags = {}
    for on in (True, False):
        dense(on)
        flags[on] = simulate(cfg, ctrls, np.array([20.0, 20.0]), pos0, steps, check_connectivity=checks).fragmented
    np.testing.assert_array_equal(flags[False], flags[True])
    assert flags[True].tolist() == [False, True]


def test_long_neighbour_lists_are_sorted_too():
    _, core, _ = _state(400, 2)
    nb = neighbour_pairs(core.positions, 6.0)  # ~100 neighbours per robot: the argsort branch
    assert nb.max_degree > 16
    for r in range(0, 800, 53):
        assert np.all(np.diff(nb.nbr[nb.ptr[r] : nb.ptr[r + 1]]) > 0)


@needs_numba
def test_the_sampled_condition_with_a_wide_radius_matches_dense_and_falls_back_when_it_would_not_pay(dense):
    from swarm_env.cbf.filter import _list_pays

    cfg, core, rng = _state(2000, 9, noise=0.1)
    u = rng.uniform(-200.0, 200.0, core.positions.shape)
    flt = SafetyFilter(cfg, gamma=5.0, condition="sampled")  # radius ~ 7 m: ~150 neighbours per robot
    radius = flt.row_radius(core.velocities, np.full(2, 5.0))
    assert _list_pays(core.positions, radius)
    dense(True)
    u_d, rep_d = flt.filter(core.positions, core.velocities, u)
    dense(False)
    u_s, rep_s = flt.filter(core.positions, core.velocities, u)
    np.testing.assert_array_equal(u_s, u_d)
    np.testing.assert_array_equal(rep_s.n_constraints, rep_d.n_constraints)
    small = SafetyFilter(cfg, gamma=0.5, condition="sampled")  # radius ~ 57 m: most of the swarm
    assert not _list_pays(core.positions, small.row_radius(core.velocities, np.full(2, 0.5)))
    assert not _list_pays(core.positions, float("inf"))  # no actuator box: no bound at all


@needs_numba
def test_the_filters_wide_list_is_reused_across_steps_with_the_fresh_lists_answers():
    """The sampled condition's radius (~7 m) is wider than the core's list: the filter keeps its own
    Verlet list. Step after step (robots moving ~1 cm, then half a swarm jumping) its answers are those
    of a filter that builds a new list every call, and it rebuilds only a few times."""
    cfg, core, rng = _state(1000, 3, noise=0.1)
    kept = SafetyFilter(cfg, gamma=5.0, condition="sampled")
    builds = 0
    for step in range(25):
        moved = core.positions + rng.normal(0.0, 0.01, core.positions.shape)
        if step == 20:
            moved[1, :500] -= 12.0  # a jump: pairs far apart come within the radius
        core.set_state(moved, core.velocities)
        u = rng.uniform(-200.0, 200.0, core.positions.shape)
        before = kept._wide_list._listed
        got = kept.filter(core.positions, core.velocities, u)
        builds += kept._wide_list._listed is not before
        want = SafetyFilter(cfg, gamma=5.0, condition="sampled").filter(core.positions, core.velocities, u)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1].n_constraints, want[1].n_constraints)
        np.testing.assert_array_equal(got[1].min_h, want[1].min_h)
    assert 2 <= builds <= 6, builds  # the first call, the jump, perhaps a growing radius


def test_a_verlet_list_refuses_a_bad_skin_or_radius_and_rebuilds_when_far_too_wide():
    from swarm_env.neighbours import VerletList

    for skin in (0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="skin must be a positive fraction"):
            VerletList(skin)
    pos = np.random.default_rng(0).uniform(0.0, 20.0, (1, 300, 2))
    vl = VerletList(0.2)
    wide = vl.get(pos, 5.0)
    assert wide.radius == pytest.approx(6.0)
    assert vl.get(pos, 4.5) is not wide and vl._listed is wide  # reused (a copy with its radius)
    for bad in (0.0, -1.0, float("nan"), float("inf")):  # checked even when a list is cached
        with pytest.raises(ValueError, match="radius must be a positive finite"):
            vl.get(pos, bad)
    with pytest.raises(TypeError, match="radius must be a real number"):
        vl.get(pos, "5")
    assert vl.get(pos.tolist(), 4.5).radius == pytest.approx(6.0)  # positions as nested lists: the same list
    narrow = vl.get(pos, 1.0)  # 6 m > 1.5 x 1.2 x 1 m: rebuilt for the smaller radius
    assert vl._listed is narrow and narrow.radius == pytest.approx(1.2)
    assert len(narrow.pair_b) < len(wide.pair_b)


def test_nearest_neighbour_is_the_same_from_the_tree(dense):
    from swarm_env.neighbours import nearest_neighbour

    _, core, _ = _state(500, 4, noise=0.3)
    dense(True)
    d_dense, i_dense = nearest_neighbour(core.positions)
    dense(False)
    d_tree, i_tree = nearest_neighbour(core.positions)
    np.testing.assert_allclose(d_tree, d_dense, rtol=0, atol=1e-12)
    assert (i_tree == i_dense).mean() > 0.99  # exact ties may pick the other robot


@pytest.mark.parametrize(
    ("radius", "error", "match"),
    [(True, TypeError, "real number"), ("1.5", TypeError, "real number"), (None, TypeError, "real number"),
     (-1.0, ValueError, "positive finite"), (float("nan"), ValueError, "positive finite")],
)  # fmt: skip
def test_neighbour_pairs_rejects_a_bad_radius(radius, error, match):
    with pytest.raises(error, match=match):
        neighbour_pairs(np.zeros((1, 3, 2)), radius)


def test_neighbour_pairs_and_row_radius_reject_bad_arrays():
    with pytest.raises(ValueError, match=r"shape \(batch, robots, 2\)"):
        neighbour_pairs(np.zeros((5, 2)), 1.0)
    with pytest.raises(ValueError, match=r"shape \(batch, robots, 2\)"):
        neighbour_pairs(np.zeros((1, 5, 3)), 1.0)
    cfg, core, _ = _state(50, 0)
    flt = SafetyFilter(cfg, gamma=5.0, condition="sampled")
    with pytest.raises(ValueError, match="gamma must be > 0"):
        flt.row_radius(core.velocities, 0.0)
    with pytest.raises(ValueError, match="velocities must be finite"):
        flt.row_radius(np.full(core.velocities.shape, np.nan), 5.0)
