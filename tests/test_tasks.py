"""The built-in tasks resist gaming: one-line policies that tear the swarm apart score below the base model."""

import numpy as np
import pytest

from swarm_env import SwarmConfig, SwarmPipeline
from swarm_env.tasks import GapTask, PeriodicTask, SourceTask


def _episode_return(task, policy, steps=400, gamma=5.0, seed=0, swarms=2):
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), task, batch_size=swarms, gamma=gamma, max_episode_steps=steps)
    obs, infos = pipe.reset(seed=seed)
    total = np.zeros(swarms)
    alive = np.ones(swarms, dtype=bool)
    for _ in range(steps):
        obs, r, term, trunc, infos = pipe.step(policy(pipe, obs, infos))
        total += np.where(alive, r.mean(axis=1), 0.0)
        alive &= ~term
    return total.mean(), infos


def base(pipe, obs, infos):
    return infos.robot["reference_action"]


def scatter(pipe, obs, infos):
    away = pipe.core.positions - pipe.core.positions.mean(axis=1, keepdims=True)
    return (pipe.config.u_max / pipe.action_scale) * away / np.abs(away).max(axis=-1, keepdims=True)


@pytest.mark.parametrize("task", [PeriodicTask(), SourceTask(), GapTask()], ids=["periodic", "source", "gap"])
def test_tearing_the_swarm_scores_below_the_base_model(task):
    r_base, info = _episode_return(task, base)
    r_scatter, info_scatter = _episode_return(task, scatter)
    assert r_scatter < r_base, (r_scatter, r_base)
    assert not info.swarm["fragmented"].any()  # the base model keeps the swarm together
    assert info_scatter.swarm["fragmented"].all()
    assert (info_scatter.swarm["success"] == 0).all()


def test_gap_task_geometry_success_and_termination():
    task = GapTask(gap=2.0)
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), task, batch_size=1, gamma=5.0)
    assert len(pipe.config.obstacles) == 2 and pipe.config.field == "source"
    obs, infos = pipe.reset(seed=0)
    assert pipe.core.positions[..., 0].max() < task.wall_x  # everyone starts before the wall
    width = np.ptp(pipe.core.positions[0, :, 1])
    assert width > task.gap  # the swarm is wider than the opening
    pipe.core.set_state(pipe.core.positions + np.array([10.0, 0.0]), 0.0)  # everyone behind, not through the opening
    _, _, term, _, infos = pipe.step(np.zeros((1, 20, 2)))
    assert not term[0]
    assert infos.swarm["success"][0] == 0.0
    assert infos.swarm["through"][0] == 0.0
    with pytest.raises(ValueError, match="gap"):
        GapTask(gap=0.0)
    with pytest.raises(ValueError, match="start_x"):
        GapTask(start_x=1.0)
    with pytest.raises(ValueError, match="source"):
        GapTask(source=(-1.0, 0.0))


def test_connected_components_agree_with_scipy():
    from scipy.sparse.csgraph import connected_components as cc

    from swarm_env.metrics import connected_components

    rng = np.random.default_rng(0)
    for batch in (1, 3, 40):
        pos = rng.uniform(0, 6, (batch, 12, 2))
        d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
        d[:, range(12), range(12)] = np.inf
        ref = [cc(d[b] <= 1.5, directed=False)[0] for b in range(batch)]
        assert list(connected_components(d, 1.5)) == ref


def test_gap_task_starts_a_long_swarm_back_from_the_wall_and_the_paper_swarms_where_they_were():
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks.builtin import FieldTask

    for case in (1, 3):  # their fronts are 0.9 m or more before the wall: centred at start_x, as always
        cfg = SwarmConfig.resolve(case)
        task = GapTask()
        pos, _ = task.initial_state(cfg, np.random.default_rng(4), 3)
        plain, _ = FieldTask.initial_state(task, cfg, np.random.default_rng(4), 3)
        np.testing.assert_array_equal(pos, plain + np.array([task.start_x, 0.0]))
    cfg = SwarmConfig.resolve(2)  # 36 robots in a 9 x 4 grid: centred at start_x its front would cross the wall
    pos, _ = GapTask().initial_state(cfg, np.random.default_rng(4), 3)
    np.testing.assert_allclose(pos[..., 0].max(axis=1), 0.0 - cfg.r_s)  # each swarm's front r_s before the wall
    pipe = SwarmPipeline(cfg, "gap", batch_size=2, gamma=5.0)  # a filtered reset accepts the start (it refused it)
    pipe.reset(seed=0)
    assert (pipe.core.positions[..., 0] <= -cfg.r_s + 1e-12).all()
