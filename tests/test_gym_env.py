"""The Gymnasium front end: SwarmCBFEnv, its vector env and the SwarmCBF-v0 registration."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from numpy.testing import assert_allclose

import swarm_env
from swarm_env import Circle, RewardWeights, SwarmConfig
from swarm_env.base_model import base_forces
from swarm_env.core import zoh_step
from swarm_env.gym_env import SwarmCBFEnv, SwarmCBFVectorEnv
from swarm_env.registration import register_envs
from swarm_env.tasks import obs_bounds, obs_dim

ENV_ID = "SwarmCBF-v0"


@pytest.fixture(scope="module", autouse=True)
def registered():
    register_envs()


def rollout(env, seed, steps, action_seed=99):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    traj = [(obs, info["reference_action"])]
    for _ in range(steps):
        action = rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32)
        obs, reward, _, _, info = env.step(action)
        traj.append((obs, np.asarray(reward), info["reference_action"], env.core.positions.copy()))
    return traj


def same(a, b):
    return len(a) == len(b) and all(
        all(np.array_equal(x, y) for x, y in zip(sa, sb, strict=True)) for sa, sb in zip(a, b, strict=True)
    )


# ---------------------------------------------------------------------- API checkers
def test_gymnasium_check_env_without_filter():
    env = gymnasium.make(ENV_ID, gamma=None)  # through make: the spec lets check_env try every render mode
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_gymnasium_check_env_with_filter():
    env = gymnasium.make(ENV_ID, gamma=5.0)
    assert env.unwrapped.safety_filter is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("gamma", [None, 5.0])
def test_stable_baselines3_check_env(gamma):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = SwarmCBFEnv(gamma=gamma)
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "unbounded observation" or "non-normalized action" warnings
        sb3_check_env(env, warn=True)


def test_spaces():
    env = SwarmCBFEnv(gamma=None)
    n, d = env.config.n_robots, obs_dim(env.config)
    assert env.observation_space.shape == (n * d,) == (940,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2 * n,)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1)
    assert np.all(env.action_space.high == 1)
    low, high = obs_bounds(env.config)
    assert np.array_equal(env.observation_space.low[d : 2 * d], low)
    assert np.array_equal(env.observation_space.high[-d:], high)


@pytest.mark.parametrize(("gamma", "steps"), [(None, 300), (5.0, 60)])
def test_observations_stay_in_space_under_bang_bang_actions(gamma, steps):
    """Full-scale actions drive the velocities to their bound u_max / eta; the finite bounds still hold."""
    env = SwarmCBFEnv(gamma=gamma, obstacles=(Circle((3.0, 0.0), 0.5),))
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for k in range(steps):
        sign = np.sign(rng.uniform(-1, 1, size=env.action_space.shape)) if k % 50 < 25 else 1.0
        full = env.config.u_max / env.pipeline.action_scale  # the whole actuator box
        obs, *_ = env.step(np.full(env.action_space.shape, full, dtype=np.float32) * sign)
        assert env.observation_space.contains(obs), k
    if gamma is None:
        assert np.abs(env.core.velocities).max() > 0.99 * env.config.u_max / env.config.eta


# ---------------------------------------------------------------------- registration
def test_register_envs_is_idempotent():
    register_envs()
    register_envs()
    spec = gymnasium.spec(ENV_ID)
    assert spec.entry_point == "swarm_env.gym_env:SwarmCBFEnv"
    assert spec.vector_entry_point == "swarm_env.gym_env:SwarmCBFVectorEnv"
    assert spec.max_episode_steps == 1500


def test_make_truncates_through_time_limit():
    env = gymnasium.make(ENV_ID, gamma=None, n_robots=4)
    assert isinstance(env.unwrapped, SwarmCBFEnv)
    assert env.spec.max_episode_steps == 1500
    time_limits = [w for w in _wrapper_chain(env) if isinstance(w, gymnasium.wrappers.TimeLimit)]
    assert len(time_limits) == 1
    assert time_limits[0]._max_episode_steps == 1500

    env = gymnasium.make(ENV_ID, gamma=None, n_robots=4, max_episode_steps=25)
    env.reset(seed=0)
    for t in range(1, 26):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (t == 25)
    # the env body itself never ends an episode, even past config.max_steps ...
    raw = SwarmCBFEnv(SwarmConfig(n_robots=4, max_steps=3), gamma=None)
    raw.reset(seed=0)
    for _ in range(10):
        _, _, terminated, truncated, _ = raw.step(raw.action_space.sample())
        assert not (terminated or truncated)
    # ... and passing max_steps to it is an error that points to max_episode_steps
    with pytest.raises(TypeError, match="max_episode_steps"):
        SwarmCBFEnv(gamma=None, n_robots=4, max_steps=3)


def _wrapper_chain(env):
    while isinstance(env, gymnasium.Wrapper):
        yield env
        env = env.env


# ---------------------------------------------------------------------- the single env
def test_actions_are_scaled_by_action_scale_clipped_to_the_box_and_validated():
    env = SwarmCBFEnv(gamma=None, n_robots=2, u_max=10.0, field="none", action_scale=4.0)
    env.reset(seed=0)
    p0 = env.core.positions.copy()
    _, _, _, _, info = env.step(np.array([3.0, -0.5, 0.0, 0.25], dtype=np.float32))
    u = np.array([[[10.0, -2.0], [0.0, 1.0]]])  # 3 * 4 N = 12 N is clipped to the 10 N box
    expected, _ = zoh_step(p0, np.zeros_like(p0), u, env.config.m, env.config.eta, env.config.T_c)
    assert_allclose(env.core.positions, expected, rtol=0, atol=1e-15)
    assert_allclose(info["applied_force"], u[0])
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0, 0, 0], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="action_scale"):
        SwarmCBFEnv(gamma=None, action_scale=0.0)


def _reference_reward(prev, pos, u, value, cfg, w, action_scale):
    """The field-following reward written out robot by robot (an independent reference); ``value(x)``
    is the field at the step's start time over its gradient scale."""
    n = len(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    seen, stack = {0}, [0]  # one connected component? (depth-first search on the r_v graph)
    while stack:
        i = stack.pop()
        for j in range(n):
            if j != i and d[i, j] <= cfg.r_v and j not in seen:
                seen.add(j)
                stack.append(j)
    split = len(seen) < n
    out = np.zeros(n)
    for i in range(n):
        climb = float(value(pos[i]) - value(prev[i]))  # a potential difference, unclipped
        out[i] += w.progress * climb / (cfg.T_c * cfg.k_P / cfg.eta)
        nb = [d[i, j] for j in range(n) if j != i and d[i, j] <= cfg.r_v]
        if nb:
            out[i] -= w.cohesion * min(np.mean([((x - cfg.r_c) / cfg.r_c) ** 2 for x in nb]), 1.0)
        else:
            out[i] -= w.isolation
        out[i] -= w.fragmentation * split
        out[i] -= w.collision * sum(d[i, j] < cfg.r_s - 1e-8 for j in range(n) if j != i)  # COLLISION_TOL
        out[i] -= w.control * float(u[i] @ u[i]) / action_scale**2
    return out


def test_reward_is_the_mean_of_the_task_rewards():
    # success=0: its potential (a robot starting or stopping to track the field) is tested in test_rewards.py
    w = RewardWeights(progress=1.5, cohesion=0.3, isolation=0.7, fragmentation=1.3, collision=2.0, control=1.0, success=0.0)
    cfg = SwarmConfig(n_robots=5, layout="ring", r_c=0.9, u_max=50.0)
    env = SwarmCBFEnv(cfg, gamma=None, task=swarm_env.PeriodicTask(reward=w))
    env.reset(seed=3)
    core = env.core
    rng = np.random.default_rng(0)
    splits = 0
    for _ in range(40):  # long enough for the swarm to scatter: isolation and fragmentation get exercised
        away = np.sign(core.positions[0] - core.positions[0].mean(axis=0)).reshape(-1)  # pull the ring apart
        action = (rng.uniform(-1, 1, size=env.action_space.shape) + 1.5 * away).astype(np.float32)
        prev = core.positions[0].copy()
        t0, field = core.time.copy(), core.field
        scale = 2 * np.pi * cfg.A / cfg.wavelength  # the periodic field's gradient scale

        def value(x, t0=t0, field=field, scale=scale):
            return field.value(x[None, None], t0)[0, 0] / scale

        _, reward, _, _, info = env.step(action)
        u = np.clip(action.astype(np.float64).reshape(-1, 2) * env.pipeline.action_scale, -50.0, 50.0)
        assert_allclose(info["applied_force"], u)
        expected = _reference_reward(prev, core.positions[0], u, value, env.config, w, env.pipeline.action_scale).mean()
        assert isinstance(reward, float)
        assert reward == pytest.approx(expected, rel=1e-12)
        splits += info["fragmented"]
    assert splits > 0


def test_infos():
    cfg = SwarmConfig(n_robots=3, init_noise=0.0, initial_positions=((0, 0), (0.5, 0), (3, 0)), field="none")
    env = SwarmCBFEnv(cfg, gamma=None)
    _, info = env.reset(seed=0)
    assert info["collisions"] == 1
    assert info["min_distance"] == pytest.approx(0.5)
    assert "cbf" not in info
    for _ in range(3):  # eq. (2) in action units, flat like the action
        assert_allclose(info["reference_action"] * env.pipeline.action_scale, base_forces(env.core).total[0].reshape(-1))
        assert info["reference_action"].shape == (6,)
        _, _, _, _, info = env.step(info["reference_action"])
        assert info["min_distance"] == env.core.min_distance()[0]


def test_seeded_multi_step_determinism_bit_identical():
    env = SwarmCBFEnv(gamma=None)
    a, b, c = rollout(env, 7, 300), rollout(env, 7, 300), rollout(env, 8, 300)
    assert same(a, b)
    assert not np.array_equal(a[0][0], c[0][0])


def test_seeded_multi_step_determinism_with_filter():
    a = rollout(SwarmCBFEnv(gamma=5.0), 7, 100)
    b = rollout(SwarmCBFEnv(gamma=5.0), 7, 100)
    assert same(a, b)


def test_reset_without_seed_continues_the_generator():
    env = SwarmCBFEnv(gamma=None)
    obs1, _ = env.reset(seed=5)
    pos1 = env.core.positions.copy()
    env.reset()
    assert not np.array_equal(pos1, env.core.positions)
    obs2, _ = env.reset(seed=5)
    assert np.array_equal(obs1, obs2)
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"init_noise": 0.0})


def test_misspelled_keyword_is_a_type_error():
    with pytest.raises(TypeError, match="n_robots"):
        SwarmCBFEnv(gamma=None, n_robot=5)
    with pytest.raises(TypeError, match="n_robots"):
        SwarmCBFVectorEnv(num_envs=2, gamma=None, n_robot=5)
    with pytest.raises(TypeError, match="n_robots"):
        gymnasium.make(ENV_ID, gamma=None, n_robot=5)
    with pytest.raises(TypeError, match="n_robots"):
        gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", gamma=None, n_robot=5)
    with pytest.raises(TypeError, match="SwarmConfig"):
        SwarmCBFEnv({"n_robots": 5}, gamma=None)


def test_unbounded_actuator_runs_without_a_box():
    """action_scale, not u_max, scales actions: an unbounded actuator is allowed (no filter box either)."""
    env = SwarmCBFEnv(gamma=None, u_max=None, n_robots=4)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(8, 20.0, dtype=np.float32))
    assert_allclose(info["applied_force"], 20.0 * env.pipeline.action_scale)
    with pytest.raises(ValueError, match="u_max"):
        SwarmCBFEnv(gamma=5.0, u_max=None, n_robots=4, backend="exact").pipeline.set_filter(5.0, actuator_box=True)


def test_bad_arguments():
    with pytest.raises(ValueError, match="render_mode"):
        SwarmCBFEnv(gamma=None, render_mode="ascii")
    with pytest.raises(ValueError, match="render_mode"):
        SwarmCBFVectorEnv(num_envs=2, gamma=None, render_mode="human")
    with pytest.raises(ValueError, match="num_envs"):
        SwarmCBFVectorEnv(num_envs=0, gamma=None)
    with pytest.raises(ValueError, match="max_episode_steps"):
        SwarmCBFVectorEnv(num_envs=2, gamma=None, max_episode_steps=0)


# ---------------------------------------------------------------------- the CBF filter in the loop
def test_actions_go_through_the_filter():
    """The filtered env moves exactly as an unfiltered one stepped with the filter's output."""
    filtered = SwarmCBFEnv(gamma=2.5, n_robots=4, layout="square", field="none")
    assert filtered.safety_filter.backend == "exact"
    assert filtered.safety_filter.gamma == 2.5
    plain = SwarmCBFEnv(gamma=None, n_robots=4, layout="square", field="none")
    filtered.reset(seed=1)
    plain.reset(seed=1)
    rng = np.random.default_rng(0)
    interventions = 0
    for _ in range(30):  # push neighbours into each other: the filter must act
        p = filtered.core.positions[0]
        action = (6.0 * (p.mean(axis=0) - p)).reshape(-1)
        _, _, _, _, info = filtered.step(action + rng.normal(0, 0.1, 8))
        plain.step(info["cbf"]["u_safe"].reshape(-1) / plain.pipeline.action_scale)
        assert np.array_equal(filtered.core.positions, plain.core.positions)
        u_nom, u_safe = info["cbf"]["u_nominal"], info["cbf"]["u_safe"]
        assert_allclose(info["cbf"]["intervention"], np.linalg.norm(u_safe - u_nom, axis=1) / 32.0, rtol=1e-12)
        assert info["cbf"]["mean_intervention"] == pytest.approx(info["cbf"]["intervention"].mean(), rel=1e-12)
        assert info["cbf"]["feasible_fraction"] == np.mean(info["cbf"]["feasible"])
        interventions += info["cbf"]["mean_intervention"] > 0
    assert interventions > 0


def test_vector_env_reports_the_filter_per_sub_env():
    envs = SwarmCBFVectorEnv(num_envs=3, gamma=5.0, max_episode_steps=2, n_robots=4, field="none")
    envs.reset(seed=0)
    actions = np.tile(np.array([6.0, 0.0, -6.0, 0.0, 6.0, 0.0, -6.0, 0.0], dtype=np.float32), (3, 1))
    for _ in range(2):
        _, _, _, trunc, infos = envs.step(actions)
        assert infos["_cbf"].all()
        assert infos["cbf"]["u_safe"].shape == (3, 4, 2)
        assert np.all(infos["cbf"]["mean_intervention"] > 0)
    assert trunc.all()
    _, _, _, _, infos = envs.step(actions)  # autoreset step: no filter report, as a reset info has none
    assert not infos["_cbf"].any()
    assert not infos["cbf"]["_mean_intervention"].any()
    assert np.array_equal(infos["cbf"]["mean_intervention"], np.zeros(3))


def test_the_filter_keeps_robots_apart():
    """Behaviour: a policy that drives every robot to the swarm's centre collides without the filter, not with it."""
    results = {}
    for gamma in (None, 5.0):
        env = SwarmCBFEnv(gamma=gamma, field="none")
        env.reset(seed=0)
        closest = np.inf
        for _ in range(100):
            p = env.core.positions[0]
            a = p.mean(axis=0) - p
            _, _, _, _, info = env.step(6.0 * (a / np.abs(a).max()).reshape(-1))
            closest = min(closest, info["min_distance"])
        results[gamma] = (closest, info)
    r_s = SwarmConfig().r_s
    assert results[None][0] < 0.5 * r_s
    closest, info = results[5.0]
    assert closest >= r_s - 1e-6
    assert info["cbf"]["mean_intervention"] > 0
    assert 0 <= info["cbf"]["feasible_fraction"] <= 1


# ---------------------------------------------------------------------- the vector env
@pytest.mark.parametrize("gamma", [None, 5.0])
def test_make_vec_shapes_and_spaces(gamma):
    envs = gymnasium.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", gamma=gamma)
    assert isinstance(envs, SwarmCBFVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.num_envs == 8
    assert envs.core.batch_size == 8
    assert envs.max_episode_steps == 1500  # the registered limit
    single = SwarmCBFEnv(gamma=None)
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    assert envs.observation_space.shape == (8, 940)
    assert envs.action_space.shape == (8, 40)
    obs, infos = envs.reset(seed=0)
    assert envs.observation_space.contains(obs)
    envs.action_space.seed(0)
    for _ in range(5):
        obs, rew, term, trunc, infos = envs.step(envs.action_space.sample())
    assert obs.dtype == np.float32
    assert envs.observation_space.contains(obs)
    assert rew.shape == term.shape == trunc.shape == (8,)
    assert term.dtype == trunc.dtype == np.bool_
    assert infos["reference_action"].shape == (8, 40)
    assert infos["min_distance"].shape == infos["collisions"].shape == (8,)
    assert ("cbf" in infos) == (gamma is not None)
    envs.close()
    envs.close()


@pytest.mark.parametrize("gamma", [None, 5.0])
def test_vector_infos_are_batched_like_sync_vector_env(gamma):
    kwargs = {"num_envs": 3, "gamma": gamma, "n_robots": 5}
    ours = gymnasium.make_vec(ENV_ID, vectorization_mode="vector_entry_point", **kwargs)
    sync = gymnasium.make_vec(ENV_ID, vectorization_mode="sync", **kwargs)
    for envs in (ours, sync):
        envs.reset(seed=0)
    actions = np.zeros((3, 10), dtype=np.float32)
    (*_, info_ours), (*_, info_sync) = ours.step(actions), sync.step(actions)

    def layout(d):
        return {k: (layout(v) if isinstance(v, dict) else (v.dtype, v.shape)) for k, v in d.items()}

    assert layout(info_ours) == layout(info_sync)


@pytest.mark.parametrize("gamma", [None, 5.0])
def test_vector_sub_env_matches_the_single_env(gamma):
    envs = gymnasium.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", gamma=gamma)
    single = SwarmCBFEnv(gamma=gamma)
    envs.reset(seed=1)
    single.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(10):  # let the sub-envs' states drift apart
        envs.step(rng.uniform(-1, 1, size=(8, 40)).astype(np.float32))
    i = 5
    core = envs.unwrapped.core
    single.core.set_state(core.positions[i : i + 1], core.velocities[i : i + 1], core.time[i : i + 1])
    task, mine = envs.unwrapped.pipeline.task, single.pipeline.task
    for key in ("_climbed", "_possible", "_counted", "_split"):  # the task's episode state (field tracking) too
        setattr(mine, key, getattr(task, key)[i : i + 1].copy())
    for _ in range(60):
        actions = rng.uniform(-1, 1, size=(8, 40)).astype(np.float32)
        obs, rew, _, _, infos = envs.step(actions)
        obs1, rew1, _, _, info1 = single.step(actions[i])
        assert np.array_equal(obs[i], obs1)
        # the progress term evaluates the field's cosine, which numpy rounds by SIMD lane: a batch of 8
        # and one swarm may differ in the last bits there (states, observations and the rest are equal)
        assert rew[i] == pytest.approx(rew1, rel=1e-12, abs=1e-12)
        assert np.array_equal(infos["reference_action"][i], info1["reference_action"])
        assert infos["min_distance"][i] == info1["min_distance"]
        if gamma is not None:
            assert np.array_equal(infos["cbf"]["intervention"][i], info1["cbf"]["intervention"])


def test_vector_autoreset_next_step_with_staggered_episodes():
    envs = SwarmCBFVectorEnv(num_envs=4, gamma=None, max_episode_steps=5, n_robots=4)
    envs.reset(seed=0)
    envs.core.steps[:2] = 2  # sub-envs 0 and 1 are 2 steps further into their episodes
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(4, 8)).astype(np.float32)
    for _ in range(2):
        _, _, _, trunc, _ = envs.step(actions)
        assert not trunc.any()
    _, _, term, trunc, _ = envs.step(actions)
    assert np.array_equal(trunc, [True, True, False, False])
    assert not term.any()
    untouched = envs.core.positions[2:].copy()

    obs, rew, term, trunc, _ = envs.step(actions)  # 0 and 1 reset now, their actions ignored
    assert np.array_equal(rew[:2], [0.0, 0.0])
    assert not trunc.any()
    assert not term.any()
    assert np.array_equal(envs.core.steps, [0, 0, 4, 4])
    assert np.array_equal(envs.core.velocities[:2], np.zeros((2, 4, 2)))
    assert np.array_equal(envs.core.time[:2], [0.0, 0.0])
    assert not np.array_equal(envs.core.positions[2:], untouched)  # the others were stepped
    d = obs_dim(envs.config)
    assert np.array_equal(obs[:2].reshape(2, 4, d)[..., :2], np.zeros((2, 4, 2)))  # at rest after reset

    _, _, _, trunc, _ = envs.step(actions)
    assert np.array_equal(trunc, [False, False, True, True])
    _, rew, _, trunc, _ = envs.step(actions)
    assert np.array_equal(rew[2:], [0.0, 0.0])
    assert not trunc.any()
    assert np.array_equal(envs.core.steps, [2, 2, 0, 0])


def test_vector_autoreset_flags_match_sync_vector_env():
    kwargs = {"num_envs": 2, "gamma": None, "n_robots": 3, "max_episode_steps": 4}
    ours = gymnasium.make_vec(ENV_ID, vectorization_mode="vector_entry_point", **kwargs)
    sync = gymnasium.make_vec(ENV_ID, vectorization_mode="sync", **kwargs)
    for envs in (ours, sync):
        envs.reset(seed=0)
    actions = np.zeros((2, 6), dtype=np.float32)
    for _ in range(11):
        _, rew_a, term_a, trunc_a, _ = ours.step(actions)
        _, rew_b, term_b, trunc_b, _ = sync.step(actions)
        assert np.array_equal(trunc_a, trunc_b)
        assert np.array_equal(term_a, term_b)
        assert np.array_equal(rew_a == 0, rew_b == 0)


def test_vector_env_seeded_determinism_bit_identical():
    def run(seed):
        envs = SwarmCBFVectorEnv(num_envs=4, gamma=None, max_episode_steps=30, n_robots=6)
        obs, _ = envs.reset(seed=seed)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(100):  # crosses several autoresets, which draw from np_random
            obs, rew, _, trunc, _ = envs.step(rng.uniform(-1, 1, size=(4, 12)).astype(np.float32))
            out += [obs, rew, trunc]
        return out

    a, b, c = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_vector_env_validates_actions():
    envs = SwarmCBFVectorEnv(num_envs=2, gamma=None, n_robots=3)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(6, dtype=np.float32))
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.full((2, 6), np.inf, dtype=np.float32))


# ---------------------------------------------------------------------- rendering
def test_render_rgb_array():
    env = SwarmCBFEnv(gamma=None, render_mode="rgb_array")
    env.reset(seed=0)
    frame0 = env.render()
    assert frame0.dtype == np.uint8
    assert frame0.ndim == 3
    assert frame0.shape[2] == 3
    for _ in range(10):
        env.step(np.ones(env.action_space.shape, dtype=np.float32))
    frame1 = env.render()
    assert frame1.shape == frame0.shape
    assert not np.array_equal(frame0, frame1)
    assert frame1.std() > 10
    env.close()
    env.close()


def test_render_human_headless_and_without_mode():
    import matplotlib

    matplotlib.use("Agg")
    env = SwarmCBFEnv(gamma=None, render_mode="human", n_robots=4)
    env.reset(seed=0)
    assert env.render() is None
    env.close()
    env = SwarmCBFEnv(gamma=None)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_vector_render_gives_one_frame_per_sub_env():
    envs = gymnasium.make_vec(
        ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", gamma=None, n_robots=4, render_mode="rgb_array"
    )
    envs.reset(seed=0)
    envs.step(np.ones((2, 8), dtype=np.float32))
    frames = envs.render()
    assert isinstance(frames, tuple)
    assert len(frames) == 2
    assert all(f.dtype == np.uint8 and f.ndim == 3 for f in frames)
    assert not np.array_equal(frames[0], frames[1])
    envs.close()
