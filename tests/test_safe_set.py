"""The safe set: what the filter's guarantee starts from, starts drawn inside it, and resets outside it refused."""

import gymnasium
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env import Circle, SwarmConfig, SwarmPipeline
from swarm_env.config import sample_initial_positions
from swarm_env.neighbours import nearest_neighbour
from swarm_env.safe_set import coasting_gap, first_violation

X = np.array([[[0.0, 0.0], [1.0, 0.0]]])
CLOSING = np.array([[[10.0, 0.0], [-10.0, 0.0]]])  # 20 m/s towards each other: the segments meet


@given(
    p=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    d=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
)
@settings(max_examples=200, deadline=None)
def test_coasting_gap_is_the_segments_distance_to_the_origin(p, d):
    p, d = np.array(p), np.array(d)
    samples = p + np.linspace(0, 1, 2001)[:, None] * d
    brute = np.sqrt((samples**2).sum(-1)).min()
    gap = coasting_gap(p[None], d[None])[0]
    assert gap <= brute + 1e-12
    assert gap >= brute - np.linalg.norm(d) / 2000 - 1e-12


def test_a_pair_at_rest_at_r_s_is_safe_and_a_closing_pair_is_not():
    cfg = SwarmConfig(n_robots=2)
    assert first_violation(cfg, X * 0.8, None, "sampled") is None
    assert first_violation(cfg, X * 0.79, None, "sampled") is not None
    bad = first_violation(cfg, X, CLOSING, "sampled")
    assert (bad.robot, bad.other, bad.distance) == (0, 1, 0.0)
    # the paper's h (eq. 9) looks one period ahead only: 1 m - 20 m/s x 0.02 s = 0.6 m < r_s
    assert first_violation(cfg, X, CLOSING, "paper").distance == pytest.approx(0.6)
    slow = CLOSING * 0.1  # 2 m/s: 0.96 m after a period, and the pair coasts (m/eta) 2 m/s = 0.1 m closer
    assert first_violation(cfg, X, slow, "paper") is None
    assert first_violation(cfg, X, slow, "sampled") is None
    assert first_violation(cfg, X * 0.85, slow, "sampled").distance == pytest.approx(0.75)


def test_a_robot_coasting_into_an_obstacle_is_outside_the_safe_set():
    cfg = SwarmConfig(n_robots=2, obstacles=(Circle((2.0, 0.0), 0.5),))
    x, v = np.array([[[0.0, 0.0], [-10.0, 0.0]]]), np.array([[[40.0, 0.0], [0.0, 0.0]]])  # robot 0 coasts 2 m: into the disc
    assert first_violation(cfg, x, v, "sampled").other == -1
    assert first_violation(cfg, x, v * 0.5, "sampled") is None  # coasts 1 m: stops 0.5 m short of the disc
    assert first_violation(cfg, x, v, "paper") is None  # the paper's set looks at the position only


@pytest.mark.parametrize("layout", ["hexagonal", "ring", "square", "rectangle", "random"])
@pytest.mark.parametrize("n", [6, 20, 300])
def test_sampled_starts_keep_every_pair_r_s_apart_and_swarm_0_of_a_batch_is_the_single_start(layout, n):
    cfg = SwarmConfig(n_robots=n, layout=layout, init_noise=0.1)
    batch = sample_initial_positions(cfg, np.random.default_rng(3), 8)
    single = sample_initial_positions(cfg, np.random.default_rng(3), 1)
    assert nearest_neighbour(batch)[0].min() >= cfg.r_s
    assert np.array_equal(batch[0], single[0])


def test_a_layout_too_tight_for_its_noise_is_a_clear_error():
    cfg = SwarmConfig(n_robots=20, layout="hexagonal", r_c=0.81, init_noise=0.5)  # 0.5 m of noise at 0.81 m spacing
    with pytest.raises(ValueError, match="lower init_noise or raise r_c"):
        sample_initial_positions(cfg, np.random.default_rng(0), 1)


def test_the_paper_grid_draws_the_same_starts_as_before():
    """The square grid cannot start a pair closer than r_s (spacing 1 m, noise 0.1 m per coordinate),
    so the rule changes none of its draws: the stream is the plain uniform one."""
    cfg = SwarmConfig.paper_case(1)
    rng = np.random.default_rng(7)
    from swarm_env.config import make_layout

    expected = make_layout(cfg) + rng.uniform(-0.1, 0.1, size=(5, 20, 2))
    assert np.array_equal(sample_initial_positions(cfg, np.random.default_rng(7), 5), expected)


def test_reset_refuses_a_start_outside_the_filters_safe_set_unless_allowed():
    pipe = SwarmPipeline(SwarmConfig(n_robots=2, layout="hexagonal"), gamma=5.0)
    with pytest.raises(ValueError, match=r"outside the CBF filter's safe set .*robots 0 and 1 of swarm 0.*allow_unsafe=True"):
        pipe.reset(positions=X, velocities=CLOSING)
    pipe.reset(positions=X, velocities=CLOSING, allow_unsafe=True)
    assert np.array_equal(pipe.core.velocities, CLOSING)
    SwarmPipeline(SwarmConfig(n_robots=2), gamma=None).reset(positions=X, velocities=CLOSING)  # no filter: no set
    mixed = SwarmPipeline(SwarmConfig(n_robots=2), batch_size=2, gamma=np.array([np.nan, 5.0]))
    mixed.reset(positions=np.concatenate([X * 0.5, X]))  # swarm 0 is unfiltered: its 0.5 m pair is its own business
    with pytest.raises(ValueError, match="robots 0 and 1 of swarm 1"):
        mixed.reset(positions=np.concatenate([X, X * 0.5]))


def test_front_ends_take_allow_unsafe_as_a_reset_option():
    class Crowded(swarm_env.Task):
        def initial_state(self, config, rng, k):
            return np.repeat(X * 0.5, k, axis=0), None

        def reward(self, ctx):
            return np.zeros((ctx.core.batch_size, ctx.core.n_robots))

    env = swarm_env.parallel_env(n_robots=2, task=Crowded(), gamma=5.0)
    with pytest.raises(ValueError, match="safe set"):
        env.reset(seed=0)
    env.reset(seed=0, options={"allow_unsafe": True})
    gym_env = gymnasium.make("SwarmCBF-v0", n_robots=2, task=Crowded())
    with pytest.raises(ValueError, match="safe set"):
        gym_env.reset(seed=0)
    gym_env.reset(seed=0, options={"allow_unsafe": True})
    with pytest.raises(ValueError, match="only 'allow_unsafe' is known"):
        gym_env.reset(seed=0, options={"allow": True})


def test_a_start_next_to_a_wall_is_outside_the_safe_set():
    from swarm_env import Segment

    pipe = SwarmPipeline(SwarmConfig(n_robots=2, obstacles=(Segment((0, -5), (0, 5)),)), gamma=5.0)
    with pytest.raises(ValueError, match=r"comes within 0\.1 m of obstacle 0"):
        pipe.reset(positions=[[[-0.1, 0.0], [-0.1, 3.0]]])
    crossing = np.array([[[-0.5, 0.0], [-0.5, 3.0]]]), np.array([[[19.0, 0.0], [0.0, 0.0]]])  # coasts 0.95 m through it
    with pytest.raises(ValueError, match="obstacle 0"):
        pipe.reset(positions=crossing[0], velocities=crossing[1])
    pipe.reset(positions=[[[-1.0, 0.0], [-1.0, 3.0]]])


def test_the_vector_env_keeps_allow_unsafe_for_its_autoresets():
    from swarm_env.gym_env import SwarmCBFVectorEnv

    cfg = SwarmConfig(n_robots=4, initial_positions=[[0, 0], [0.5, 0], [3, 0], [0, 3]], init_noise=0.0)
    envs = SwarmCBFVectorEnv(2, cfg, max_episode_steps=2)
    obs, infos = envs.reset(seed=0, options={"allow_unsafe": True})
    for _ in range(5):  # two autoresets
        obs, rewards, terms, truncs, infos = envs.step(np.zeros((2, 8)))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((X, None, "exact"), "condition must be one of"),
        ((X[0], None, "sampled"), "positions must have shape"),
        ((X, CLOSING[0], "sampled"), "velocities must have the shape"),
    ],
)
def test_first_violation_refuses_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        first_violation(SwarmConfig(n_robots=2), *args)
