"""The safety cost (Safety-Gymnasium convention): per robot, the other robots closer than r_s plus 1
for an obstacle contact; computed once in the pipeline and the same in every front end."""

import gymnasium
import numpy as np
import pytest

import swarm_env
from swarm_env import SwarmConfig
from swarm_env.gym_env import SwarmCBFEnv, SwarmCBFVectorEnv
from swarm_env.obstacles import Circle, Segment
from swarm_env.pipeline import SwarmPipeline
from swarm_env.policies import RandomPolicy

R_S = SwarmConfig().r_s


def _cost_at(config, positions, **control):
    """The step info's cost after one step with zero input from rest at ``positions`` (nothing moves)."""
    pipe = SwarmPipeline(config, gamma=None, **control)
    pipe.reset(positions=np.asarray(positions, dtype=np.float64)[None])
    _, _, _, _, infos = pipe.step(np.zeros((1, config.n_robots, 2)))
    return infos


def test_cost_counts_the_close_pairs_of_each_robot():
    # robots 0 and 1 at 0.5 r_s, robot 2 at 0.9 r_s from robot 1 only, robot 3 far away
    infos = _cost_at(SwarmConfig(n_robots=4), [[0, 0], [0.5 * R_S, 0], [1.4 * R_S, 0], [20, 0]])
    np.testing.assert_array_equal(infos.robot["cost"], [[1.0, 2.0, 1.0, 0.0]])
    assert infos.robot["cost"].dtype == np.float64
    assert infos.swarm["cost"].tolist() == [4.0]
    assert infos.swarm["cost"][0] == 2 * infos.swarm["collisions"][0]  # each pair costs both its robots


def test_a_pair_on_r_s_costs_nothing():
    # the filter holds pairs on r_s up to round-off: such a pair is no collision and no cost
    infos = _cost_at(SwarmConfig(n_robots=2), [[0, 0], [R_S * (1 - 1e-12), 0]])
    np.testing.assert_array_equal(infos.robot["cost"], [[0.0, 0.0]])


@pytest.mark.parametrize("shape", ["wall", "disc"])
def test_cost_counts_an_obstacle_contact(shape):
    # robot 0 at 0.4 r_s from the obstacle (< r_s / 2, the distance the filter keeps), robot 1 at 0.6 r_s
    obstacle, surface = (Segment([0.0, -5.0], [0.0, 5.0]), 0.0) if shape == "wall" else (Circle([0.0, 0.0], 1.0), 1.0)
    cfg = SwarmConfig(n_robots=3, field="none", obstacles=(obstacle,))
    infos = _cost_at(cfg, [[surface + 0.4 * R_S, 0.0], [-surface - 0.6 * R_S, 0.0], [8.0, 0.0]])
    np.testing.assert_array_equal(infos.robot["cost"], [[1.0, 0.0, 0.0]])


def test_a_robot_in_a_corner_costs_one_and_its_close_neighbour_adds_one():
    walls = (Segment([0.0, 0.0], [5.0, 0.0]), Segment([0.0, 0.0], [0.0, 5.0]))
    cfg = SwarmConfig(n_robots=2, field="none", obstacles=walls)
    infos = _cost_at(cfg, [[0.3 * R_S, 0.3 * R_S], [0.3 * R_S, 1.1 * R_S]])  # 0.8 r_s apart
    np.testing.assert_array_equal(infos.robot["cost"], [[2.0, 2.0]])  # 0: corner + pair; 1: wall x = 0 + pair


def test_cost_uses_the_filters_obstacle_distance():
    cfg = SwarmConfig(n_robots=2, field="none", obstacles=(Segment([0.0, -5.0], [0.0, 5.0]),))
    pos = [[0.7 * R_S, 0.0], [-0.3 * R_S, 5 * R_S]]
    np.testing.assert_array_equal(_cost_at(cfg, pos).robot["cost"], [[0.0, 1.0]])
    wide = _cost_at(cfg, pos, filter_options={"obstacle_distance": 0.8 * R_S})
    np.testing.assert_array_equal(wide.robot["cost"], [[1.0, 1.0]])


def _inward(positions):
    """Actions pushing every robot at full action towards its swarm's centroid (robots collide)."""
    d = positions.mean(axis=-2, keepdims=True) - positions
    return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)


def test_every_front_end_reports_the_pipelines_cost():
    steps, kw = 40, {"task": "gap", "gamma": None}
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), **kw)
    pipe.reset(seed=3)
    par = swarm_env.parallel_env(**kw)
    par.reset(seed=3)
    gym_env = SwarmCBFEnv(**kw)
    gym_env.reset(seed=3)
    vec = SwarmCBFVectorEnv(num_envs=1, **kw)
    vec.reset(seed=3)
    pytest.importorskip("stable_baselines3")
    from swarm_env.rl import RobotSlotVecEnv

    slots = RobotSlotVecEnv(1, **kw)
    slots.seed(3)
    slots.reset()
    seen = []
    for _ in range(steps):
        a = _inward(pipe.core.positions)
        _, _, _, _, infos = pipe.step(a)
        want = infos.robot["cost"][0]
        _, _, _, _, par_infos = par.step({f"robot_{i}": a[0, i] for i in range(20)})
        _, _, _, _, gym_info = gym_env.step(a[0].reshape(-1))
        _, _, _, _, vec_info = vec.step(a.reshape(1, -1))
        _, _, _, slot_infos = slots.step(a[0])
        np.testing.assert_array_equal([par_infos[f"robot_{i}"]["cost"] for i in range(20)], want)
        np.testing.assert_array_equal(gym_info["cost"], want)
        np.testing.assert_array_equal(vec_info["cost"][0], want)
        np.testing.assert_array_equal([s["cost"] for s in slot_infos], want)
        seen.append(want.sum())
    assert max(seen) > 0  # without the filter, pushed together, the robots collide


def test_cost_is_zero_behind_the_filter_and_positive_without_it():
    for gamma in (5.0, None):
        pipe = SwarmPipeline(SwarmConfig.paper_case(1), task="gap", batch_size=2, gamma=gamma)
        obs, _ = pipe.reset(seed=0)
        policy = RandomPolicy(0)
        total = 0.0
        for k in range(150):
            # random actions, with a push to the centroid every other step to bring robots together
            a = policy(obs) + (3.0 * _inward(pipe.core.positions) if k % 2 else 0.0)
            obs, _, _, _, infos = pipe.step(a)
            total += infos.robot["cost"].sum()
            np.testing.assert_array_equal(infos.swarm["cost"], infos.robot["cost"].sum(axis=1))
        if gamma is None:
            assert total > 0
        else:
            assert total == 0.0


def test_gymnasium_make_has_the_cost():
    env = gymnasium.make("SwarmCBF-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(40))
    assert info["cost"].shape == (20,)
    assert info["cost"].sum() == 0.0
