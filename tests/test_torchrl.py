"""The TorchRL front end: specs, the same trajectory as the PettingZoo env, partial resets, the cost."""

import numpy as np
import pytest

pytest.importorskip("torchrl")  # the third-party package (the torchrl extra); our module is imported below

import torch
from torchrl.envs.utils import check_env_specs, step_mdp

import swarm_env
import swarm_env.obstacles
from swarm_env.core import COLLISION_TOL
from swarm_env.torchrl import SwarmEnv, robot_cost

SMALL = {"n_robots": 6, "layout": "hexagonal"}


@pytest.mark.parametrize("task", ["periodic", "source", "gap"])
def test_check_env_specs(task):
    env = SwarmEnv(task=task, batch_size=3, gamma=5.0, max_episode_steps=8)
    check_env_specs(env, seed=0)
    assert env.group_map["agents"][0] == "robot_0"


def test_specs_layout():
    env = SwarmEnv(batch_size=4, gamma=None, max_episode_steps=5, **SMALL)
    td = env.reset()
    n, d = 6, env.pipeline.observation_bounds()[0].size
    assert td["agents", "observation"].shape == (4, n, d)
    assert td["agents", "cost"].shape == (4, n, 1)
    assert td["done"].shape == (4, 1) and td["agents", "done"].shape == (4, n, 1)
    assert env.full_action_spec["agents", "action"].shape == (4, n, 2)
    assert env.full_reward_spec["agents", "reward"].shape == (4, n, 1)
    # without the filter the report is the identity
    td = env.rand_step(td)
    assert td["next", "info", "mean_intervention"].eq(0).all() and td["next", "info", "filtered"].eq(0).all()


@pytest.mark.parametrize(("task", "gamma"), [("gap", 5.0), ("periodic", None), ("source", 2.0)])
def test_same_trajectory_as_parallel_env(task, gamma):
    """The same seed and actions give the PettingZoo env's observations and rewards bit for bit."""
    steps = 25
    pz = swarm_env.parallel_env(task=task, gamma=gamma, max_episode_steps=steps)
    env = SwarmEnv(task=task, batch_size=1, gamma=gamma, max_episode_steps=steps)
    obs, _ = pz.reset(seed=3)
    env.set_seed(3)
    td = env.reset()
    agents = pz.possible_agents
    np.testing.assert_array_equal(td["agents", "observation"][0].numpy(), np.stack([obs[a] for a in agents]))
    rng = np.random.default_rng(0)
    for t in range(steps):
        act = rng.uniform(-1, 1, (len(agents), 2)).astype(np.float32)
        obs, rew, term, trunc, infos = pz.step(dict(zip(agents, act)))
        td["agents", "action"] = torch.from_numpy(act)[None]
        td = env.step(td)
        nxt = td["next"]
        np.testing.assert_array_equal(nxt["agents", "observation"][0].numpy(), np.stack([obs[a] for a in agents]))
        # float32 is the reward spec's dtype: the PettingZoo env's float64 rewards rounded once
        np.testing.assert_array_equal(nxt["agents", "reward"][0, :, 0].numpy(), np.float32([rew[a] for a in agents]))
        assert bool(nxt["truncated"][0, 0]) == trunc["robot_0"] == (t == steps - 1)
        assert nxt["info", "min_distance"][0].item() == np.float32(infos["robot_0"]["min_distance"])
        td = step_mdp(td)


def test_partial_reset_leaves_the_others_untouched():
    env = SwarmEnv(task="gap", batch_size=4, gamma=5.0, max_episode_steps=50, **SMALL)
    env.set_seed(1)
    td = env.reset()
    for _ in range(5):
        td = env.rand_step(td)
        td = td["next"].clone()
    before = env.pipeline.state().copy()
    steps_before = env.pipeline.core.steps.copy()
    mask = torch.tensor([[False], [True], [False], [False]])
    td.set("_reset", mask)
    out = env.reset(td)
    after = env.pipeline.state()
    keep = [0, 2, 3]
    np.testing.assert_array_equal(after[keep], before[keep])
    np.testing.assert_array_equal(env.pipeline.core.steps[keep], steps_before[keep])
    assert env.pipeline.core.steps[1] == 0 and not np.array_equal(after[1], before[1])
    np.testing.assert_array_equal(out["agents", "observation"].numpy(), env.pipeline.observe())
    # the group's reset key works as well
    td = out.clone()
    td.set(("agents", "_reset"), torch.zeros(4, 6, 1, dtype=torch.bool).index_fill_(0, torch.tensor([3]), True))
    env.reset(td)
    assert env.pipeline.core.steps[3] == 0 and env.pipeline.core.steps[0] == 5


def test_random_policy_behind_the_filter_has_no_collision():
    env = SwarmEnv(task="gap", batch_size=4, gamma=5.0, max_episode_steps=60)
    env.set_seed(0)
    td = env.rollout(60, break_when_any_done=False)
    assert td["next", "info", "collisions"].sum().item() == 0
    assert td["next", "agents", "cost"].sum().item() == 0
    assert td["next", "info", "mean_intervention"].gt(0).any()  # the filter did act
    assert td["next", "truncated"][:, -1].all()


def test_cost_counts_close_pairs_and_obstacle_contacts():
    """Without the filter, robots pushed together get the cost: one per robot closer than r_s, +1 at an obstacle."""
    env = SwarmEnv(task="gap", batch_size=1, gamma=None, max_episode_steps=5, **SMALL)
    env.reset()
    pipe = env.pipeline
    r_s = pipe.config.r_s
    pos = pipe.core.positions.copy()
    pos[0, 1] = pos[0, 0] + [0.5 * r_s, 0.0]  # robot 1 on top of robot 0
    wall = pipe.config.obstacles[0]
    pos[0, 5] = wall.nearest_point(pos[0, 5]) + [0.0, 0.1 * r_s]  # robot 5 against a wall
    pipe.reset(positions=pos, allow_unsafe=True)
    cost = robot_cost(pipe, pipe.state_infos())
    d = np.linalg.norm(pos[0, :, None] - pos[0, None], axis=-1)
    np.fill_diagonal(d, np.inf)
    touch = np.zeros(6, dtype=bool)
    for obstacle in pipe.config.obstacles:
        touch |= swarm_env.obstacles.signed_distance(obstacle, pos[0])[0] < r_s / 2 - COLLISION_TOL
    np.testing.assert_array_equal(cost[0], (d < r_s - COLLISION_TOL).sum(axis=1) + touch)
    assert cost[0, 0] >= 1 and cost[0, 1] >= 1 and touch[5]
    with pytest.raises(ValueError, match="batch_size"):
        SwarmEnv(batch_size=0)
