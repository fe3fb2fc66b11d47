import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pettingzoo.test import parallel_api_test

import swarm_env
from swarm_env import BaseModelPolicy, Circle, SwarmConfig
from swarm_env.base_model import base_forces
from swarm_env.tasks import obs_labels


def test_parallel_api_test_passes():
    env = swarm_env.parallel_env(max_episode_steps=1100)  # longer than num_cycles: all 1000 cycles run
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=1000)


def test_parallel_api_test_with_obstacles_and_unbounded_input():
    env = swarm_env.parallel_env(n_robots=5, u_max=None, obstacles=(Circle((0, 3), 1.0),), max_episode_steps=50)
    parallel_api_test(env, num_cycles=100)


def test_agents_and_spaces():
    env = swarm_env.parallel_env(SwarmConfig.paper_case(2))
    assert env.possible_agents == [f"robot_{i}" for i in range(36)]
    assert env.agents == []
    obs, infos = env.reset(seed=3)
    assert env.agents == env.possible_agents
    space = env.observation_space("robot_0")
    assert space.shape == (4 + 5 * 8 + 3,)
    assert space.dtype == np.float32
    assert len(obs_labels(env.config)) == space.shape[0]
    assert env.action_space("robot_5").shape == (2,)
    assert env.action_space("robot_5").high.tolist() == [1.0, 1.0]
    assert env.action_space("robot_5") is env.action_space("robot_5")
    assert env.state().shape == (36, 4) == env.state_space.shape


def test_observations_stay_in_space_along_an_episode():
    env = swarm_env.parallel_env(max_episode_steps=200, obstacles=(Circle((3.0, 0.0), 0.5),))
    policy = BaseModelPolicy()
    obs, infos = env.reset(seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        actions = policy(obs, infos)
        actions = {a: v + rng.normal(scale=20, size=2).astype(np.float32) for a, v in actions.items()}
        obs, rewards, term, trunc, infos = env.step(actions)
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), a
    assert all(trunc.values())
    assert env.core.steps[0] == 200


def test_observation_content():
    cfg = SwarmConfig(
        n_robots=3,
        n_neighbors=2,
        field="none",
        init_noise=0.0,
        initial_positions=((0, 0), (1.2, 0), (0, 3)),
        obstacles=(Circle((0, -1.5), 0.5),),
    )
    env = swarm_env.parallel_env(cfg)
    obs, _ = env.reset(seed=0)
    o = obs["robot_0"]
    assert_allclose(o[4:9], [1.2, 0, 0, 0, 1])  # nearest neighbour, within r_v
    assert_allclose(o[9:14], 0)  # robot_2 is 3 m away: beyond r_v, empty slot
    assert_allclose(o[-3:], [0, -1.0, 1])  # obstacle rim point 1 m below
    assert_allclose(obs["robot_2"][4:14], 0)  # isolated robot sees nobody
    assert_allclose(obs["robot_2"][-3:], 0)  # obstacle 4 m away: out of range


def test_reference_action_is_the_base_model():
    env = swarm_env.parallel_env()
    obs, infos = env.reset(seed=1)
    for _ in range(3):
        ref = base_forces(env.core).total[0]
        for i, a in enumerate(env.agents):  # eq. (2) in action units, exactly
            assert np.array_equal(infos[a]["reference_action"] * env.pipeline.action_scale, ref[i])
        obs, r, te, tr, infos = env.step(BaseModelPolicy()(obs, infos))


def test_multi_step_determinism_bit_identical():
    def rollout(seed):
        env = swarm_env.parallel_env(max_episode_steps=300)
        obs, infos = env.reset(seed=seed)
        act_rng = np.random.default_rng(99)
        traj = []
        for _ in range(300):
            actions = {a: infos[a]["reference_action"] + act_rng.normal(size=2) for a in env.agents}
            obs, rew, term, trunc, infos = env.step(actions)
            traj.append((env.state().copy(), np.stack(list(obs.values())), np.array(list(rew.values()))))
        return traj

    a, b, c = rollout(7), rollout(7), rollout(8)
    for (sa, oa, ra), (sb, ob, rb) in zip(a, b):
        assert np.array_equal(sa, sb)
        assert np.array_equal(oa, ob)
        assert np.array_equal(ra, rb)
    assert not np.array_equal(a[0][0], c[0][0])


def test_reset_without_seed_continues_the_generator():
    env = swarm_env.parallel_env()
    env.reset(seed=5)
    s1 = env.state().copy()
    env.reset()
    assert not np.array_equal(s1, env.state())


def test_actions_are_clipped_and_validated():
    env = swarm_env.parallel_env(n_robots=2, u_max=10.0, action_scale=5.0)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"robot_0": np.array([10.0, -0.6]), "robot_1": np.array([0.0, -16.0])})
    assert_allclose(infos["robot_0"]["applied_force"], [10.0, -3.0])  # 50 N clipped to the 10 N box
    assert_allclose(infos["robot_1"]["applied_force"], [0.0, -10.0])
    with pytest.raises(ValueError, match="finite"):
        env.step({"robot_0": np.array([np.nan, 0.0]), "robot_1": np.zeros(2)})
    with pytest.raises(ValueError, match="missing"):
        env.step({"robot_0": np.zeros(2)})
    with pytest.raises(ValueError, match="shape"):
        env.step({"robot_0": np.zeros(3), "robot_1": np.zeros(2)})


def test_misspelled_keyword_is_an_error():
    with pytest.raises(TypeError, match="n_robots"):
        swarm_env.parallel_env(n_robot=5)
    with pytest.raises(ValueError, match="render_mode"):
        swarm_env.parallel_env(render_mode="ascii")


def test_infos_report_distances_and_collisions():
    cfg = SwarmConfig(n_robots=3, init_noise=0.0, initial_positions=((0, 0), (0.5, 0), (3, 0)), field="none")
    env = swarm_env.parallel_env(cfg)
    _, infos = env.reset(seed=0)
    assert infos["robot_2"]["collisions"] == 1
    assert infos["robot_2"]["min_distance"] == pytest.approx(0.5)
    _, rewards, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["robot_0"]["min_distance"] == pytest.approx(env.core.min_distance()[0])
    # the colliding pair is penalised, the isolated robot is not
    assert rewards["robot_0"] < -5
    assert rewards["robot_2"] > -5


def test_rendering_rgb_array():
    env = swarm_env.parallel_env(render_mode="rgb_array", obstacles=(Circle((4, 0), 1.0),))
    obs, infos = env.reset(seed=0)
    frame0 = env.render()
    assert frame0.dtype == np.uint8
    assert frame0.ndim == 3
    assert frame0.shape[2] == 3
    for _ in range(20):
        obs, *_rest, infos = env.step(BaseModelPolicy()(obs, infos))
    frame1 = env.render()
    assert frame1.shape == frame0.shape
    assert not np.array_equal(frame0, frame1)  # the picture follows the state
    assert frame1.std() > 10  # not a blank canvas
    env.close()
    env.close()  # double close is fine


def test_rendering_human_mode_runs_headless():
    import matplotlib

    matplotlib.use("Agg")
    env = swarm_env.parallel_env(render_mode="human", n_robots=4, max_episode_steps=3)
    obs, infos = env.reset(seed=0)
    assert env.render() is None
    env.close()


def test_render_without_mode_warns():
    env = swarm_env.parallel_env()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_base_model_climbs_a_source_field_and_stays_together():
    """Behaviour test: the base model carries the swarm to an odour source without breaking it.

    Terminal speed is k_P / eta = 0.2 m/s, so 40 s cover the 6.3 m to the source.
    """
    env = swarm_env.parallel_env(field="source", source=(6.0, 2.0), max_episode_steps=2000)
    policy = BaseModelPolicy()
    obs, infos = env.reset(seed=0)
    start = env.state()[:, :2].mean(0)
    while env.agents:
        obs, rewards, term, trunc, infos = env.step(policy(obs, infos))
    end = env.state()[:, :2].mean(0)
    assert np.linalg.norm(end - np.array([6.0, 2.0])) < 0.25 * np.linalg.norm(start - np.array([6.0, 2.0]))
    # still one connected swarm: every robot has a neighbour within r_v
    assert env.core.geometry.neighbours[0].any(axis=1).all()


def test_obstacle_term_keeps_robots_off_a_wall():
    wall = swarm_env.Segment((-10.0, -2.2), (10.0, -2.2))
    env = swarm_env.parallel_env(field="source", source=(0.0, -20.0), obstacles=(wall,), max_episode_steps=600, k_O=200.0)
    obs, infos = env.reset(seed=0)
    policy = BaseModelPolicy()
    while env.agents:
        obs, _, _, _, infos = env.step(policy(obs, infos))
    assert env.state()[:, 1].min() > -2.2  # pushed towards the wall by the field, never through it
