import numpy as np
import pytest
from numpy.testing import assert_allclose
from pettingzoo.test import parallel_api_test

import swarm_env
from swarm_env import BaseModelPolicy, SwarmConfig
from swarm_env.base_model import base_forces
from swarm_env.wrappers import CBFSafetyFilter


def test_wrapped_env_passes_parallel_api_test():
    env = CBFSafetyFilter(swarm_env.parallel_env(max_episode_steps=200), gamma=5.0)
    parallel_api_test(env, num_cycles=300)


def test_infos_carry_each_robots_report():
    env = CBFSafetyFilter(swarm_env.parallel_env(), gamma=5.0)
    obs, infos = env.reset(seed=0)
    actions = {a: np.full(2, 150.0 / 32.0) * (1 if i % 2 else -1) for i, a in enumerate(env.agents)}
    _, _, _, _, infos = env.step(actions)
    rep = infos["robot_3"]["cbf"]
    assert set(rep) >= {"u_nominal", "u_safe", "n_active", "min_h", "feasible", "fallback", "status", "intervention"}
    assert_allclose(rep["u_nominal"], 150.0)  # newtons
    assert_allclose(infos["robot_3"]["applied_force"], rep["u_safe"])
    assert any(infos[a]["cbf"]["n_active"] > 0 for a in env.agents)


def test_reference_action_behind_the_filter_is_eq_14():
    env = CBFSafetyFilter(swarm_env.parallel_env(obstacles=(swarm_env.Circle((0, -2.6), 0.5),)), gamma=5.0)
    _, infos = env.reset(seed=0)
    f = base_forces(env.unwrapped.core)
    assert np.abs(f.f_O).max() > 0  # the obstacle term exists here ...
    scale = env.unwrapped.pipeline.action_scale
    for i, a in enumerate(env.agents):
        assert np.array_equal(infos[a]["reference_action"] * scale, f.raw[0, i])  # ... and is left to the CBF
    # the env's own accessor agrees with the infos (it returned eq. 2 behind the filter before)
    assert np.array_equal(env.unwrapped.reference_actions() * scale, f.raw[0])
    assert np.array_equal(env.reference_actions() * scale, f.raw[0])


@pytest.mark.parametrize("policy", ["random", "base"])
def test_filter_makes_any_policy_safe(policy):
    env = CBFSafetyFilter(swarm_env.parallel_env(max_episode_steps=300), gamma=5.0)
    obs, infos = env.reset(seed=1)
    base = BaseModelPolicy()
    worst = np.inf
    while env.agents:
        if policy == "random":
            actions = {a: 6.25 * env.action_space(a).sample() for a in env.agents}  # up to the 200 N box
        else:
            actions = base(obs, infos)
        obs, _, _, _, infos = env.step(actions)
        worst = min(worst, infos["robot_0"]["min_distance"])
    assert worst >= env.unwrapped.config.r_s - 1e-3


def test_without_filter_the_base_model_violates_r_s():
    """The paper's Fig. 3: without the CBF the swarm squeezed at T_f = 8 s breaks the safe distance."""
    env = swarm_env.parallel_env(max_episode_steps=400)
    obs, infos = env.reset(seed=1)
    worst = np.inf
    while env.agents:
        obs, _, _, _, infos = env.step(BaseModelPolicy()(obs, infos))
        worst = min(worst, infos["robot_0"]["min_distance"])
    assert worst < env.config.r_s


def test_intervention_penalty():
    def total_reward(penalty):
        env = CBFSafetyFilter(swarm_env.parallel_env(), gamma=5.0, intervention_penalty=penalty)
        env.reset(seed=0)
        actions = {a: np.full(2, 6.25 * (-1) ** i) for i, a in enumerate(env.agents)}
        _, rewards, _, _, infos = env.step(actions)
        dev = sum(np.linalg.norm(infos[a]["cbf"]["u_safe"] - infos[a]["cbf"]["u_nominal"]) for a in env.agents)
        return sum(rewards.values()), dev

    r0, dev = total_reward(0.0)
    r1, _ = total_reward(0.5)
    assert dev > 0
    assert r1 == pytest.approx(r0 - 0.5 * dev / 32.0)  # the penalty is in action units


def test_wrapper_validation():
    with pytest.raises(TypeError, match="parallel env"):
        CBFSafetyFilter(object())
    with pytest.raises(TypeError, match="relaxation_weight"):
        CBFSafetyFilter(swarm_env.parallel_env(), relaxation_weigth=3.0)
    with pytest.raises(ValueError, match="intervention_penalty"):
        CBFSafetyFilter(swarm_env.parallel_env(), intervention_penalty=-1.0)
    with pytest.raises(ValueError, match="already has a safety filter"):
        CBFSafetyFilter(CBFSafetyFilter(swarm_env.parallel_env()))


def test_cvxpy_backend_in_the_wrapper_matches_exact():
    cfg = SwarmConfig(n_robots=6, layout="hexagonal")
    outs = []
    for backend in ("exact", "cvxpy"):
        options = {"on_solver_failure": "report"} if backend == "cvxpy" else {}  # no exact answers inside cvxpy's
        env = CBFSafetyFilter(swarm_env.parallel_env(cfg), gamma=5.0, backend=backend, **options)
        env.reset(seed=4)
        rng = np.random.default_rng(0)
        for _ in range(10):
            _, _, _, _, infos = env.step({a: rng.uniform(-6.25, 6.25, 2) for a in env.agents})
        outs.append(env.unwrapped.state())
    assert_allclose(outs[0], outs[1], atol=1e-5)
