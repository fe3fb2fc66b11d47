"""The task rewards rank controllers as their success does; progress cannot be farmed; gamma ranges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env import SwarmConfig, SwarmPipeline
from swarm_env.control import ControlSpec, GammaRange
from swarm_env.evaluation.episodes import evaluate
from swarm_env.tasks import GapTask, PeriodicTask, SourceTask


class Stand:
    def __call__(self, obs):
        return np.zeros((*obs.shape[:2], 2))


class Rigid:  # every robot the same force along +x, the base model's free-speed force: a rigid translation
    def __call__(self, obs):
        a = np.zeros((*obs.shape[:2], 2))
        a[..., 0] = 4.0 / 32.0
        return a


class Chatter:  # full force back and forth along x, every step
    def __init__(self):
        self.k = 0

    def reset(self):
        self.k = 0

    def __call__(self, obs):
        self.k += 1
        a = np.zeros((*obs.shape[:2], 2))
        a[..., 0] = 1.0 if self.k % 2 else -1.0
        return a


class Detour:  # open loop round the end of the upper wall
    def __init__(self):
        self.k = 0

    def reset(self):
        self.k = 0

    def __call__(self, obs):
        self.k += 1
        a = np.zeros((*obs.shape[:2], 2))
        a[..., 1 if self.k < 450 else 0] = 1.0
        return a


HAND_WRITTEN = {
    "base": "base",
    "field+base": "field+base",
    "convoy+base": "convoy+base",
    "rigid": Rigid(),
    "stand": Stand(),
    "chatter": Chatter(),
    "detour": Detour(),
}


@pytest.fixture(scope="module")
def gap_results():
    # 8 episodes: with 4, one torn field+base episode (return -1510, below standing still) put its mean
    # return 27 under convoy+base's at gamma 1 with 0.11 more mean success, at the noise margin below
    return evaluate(HAND_WRITTEN, task="gap", gammas=(1.0, 5.0), episodes=8, seed=0)


@pytest.mark.parametrize("gamma", [1.0, 5.0])
def test_gap_return_ranks_hand_written_policies_as_their_success(gap_results, gamma):
    m = gap_results[gap_results["gamma"] == gamma].groupby("controller")[["return", "success"]].mean()
    assert m.loc["field+base", "success"] > m.loc["base", "success"]  # the one-liner that passes the gap better
    for a in m.index:
        for b in m.index:
            if m.loc[a, "success"] > m.loc[b, "success"] + 0.1:  # means over 8 episodes: a margin for the noise
                assert m.loc[a, "return"] > m.loc[b, "return"], (gamma, a, b, m.to_dict())
    for name in m.index:  # no policy out-scores the base model unless it beats it on success
        if m.loc[name, "return"] > m.loc["base", "return"]:
            assert m.loc[name, "success"] > m.loc["base", "success"], (gamma, name, m.to_dict())


def test_standing_still_chattering_and_the_detour_do_not_succeed(gap_results):
    rows = gap_results[gap_results["controller"].isin(["stand", "chatter", "detour"])]
    assert (rows["success"] == 0).all()


def test_periodic_and_source_success_is_not_met_by_standing_still():
    df = evaluate({"base": "base", "stand": Stand(), "field": "field"}, task="periodic", gammas=(5.0,), episodes=2)
    m = df.groupby("controller")[["return", "success"]].mean()
    assert m.loc["stand", "success"] == 0.0
    assert m.loc["base", "success"] > 0.5  # the base model tracks the field's motion
    assert m.loc["base", "return"] > m.loc["stand", "return"]
    df = evaluate({"field": "field", "stand": Stand()}, task="source", gammas=(5.0,), episodes=2, max_episode_steps=300)
    m = df.groupby("controller")[["return", "success"]].mean()
    assert m.loc["stand", "success"] == 0.0
    assert m.loc["field", "success"] > 0.3  # full action towards the source reaches it within 6 s
    assert m.loc["field", "return"] > m.loc["stand", "return"]


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**16), scale=st.floats(0.2, 3.0))
def test_gap_progress_is_a_potential_difference(seed, scale):
    """Whatever the actions (random, large: robots cross the wall line both ways), the progress summed
    over the steps is the first goal distance minus the last: nothing can be farmed by going back and forth."""
    task = GapTask(start_x=-1.5)
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), task, batch_size=2, gamma=None)
    pipe.reset(seed=seed)
    task = pipe.task  # the pipeline's own copy
    d0 = task.goal_distance(pipe.core.positions, task._through)
    total = np.zeros((2, 20))
    rng = np.random.default_rng(seed)
    for k in range(40):
        a = scale * rng.uniform(-1, 1, size=(2, 20, 2)) + (2.0 if k < 20 else -2.0) * np.array([1.0, 0.0])
        pipe.step(a)
        total += task._step_progress
    d1 = task.goal_distance(pipe.core.positions, task._through)
    np.testing.assert_allclose(total, d0 - d1, atol=1e-9)


def test_gap_success_counts_only_robots_through_the_opening():
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), GapTask(), batch_size=1, gamma=5.0, residual=True, max_episode_steps=1000)
    obs, _ = pipe.reset(seed=0)
    for _ in range(1000):  # base + full action along the field: passes the opening at gamma 5
        obs, _, term, _, infos = pipe.step(obs[..., 2:4].astype(np.float64))
        if term[0]:
            break
    assert term[0]
    assert infos.swarm["success"][0] == 1.0
    assert infos.swarm["through"][0] == 1.0
    assert pipe.task.through.shape == (1, 20) and pipe.task.through.all()  # the per-robot flags behind the fraction
    pipe.task.through[0, 0] = False  # a copy: the task's own flags are unchanged
    assert pipe.task.through.all()


def test_gamma_range_parses_samples_and_shows_in_the_observation():
    assert GammaRange.parse("0.5:20") == GammaRange(0.5, 20.0)
    for bad in ("5", "a:b", "1:2:3", "-1:2", "3:1"):
        with pytest.raises(ValueError, match=r"GammaRange|LOW:HIGH"):
            GammaRange.parse(bad)
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), GapTask(), batch_size=64, control=ControlSpec(gamma=GammaRange(0.5, 20.0)))
    obs, _ = pipe.reset(seed=0)
    g = pipe.gamma
    assert g.min() >= 0.5 and g.max() <= 20.0
    assert len(np.unique(g)) == 64  # one draw per swarm
    assert abs(np.log(g).mean() - np.log(np.sqrt(10.0))) < 0.4  # log-uniform: centred on the geometric mean
    assert obs.shape == (64, 20, 50)
    np.testing.assert_allclose(obs[:, 0, 47], np.log10(g), rtol=1e-6)
    assert (obs[..., 48] == 1).all() and (obs[..., 49] == 0).all()  # behind the filter, sampled condition
    first = g.copy()
    pipe.reset(indices=[3])
    assert pipe.gamma[3] != first[3]
    np.testing.assert_array_equal(np.delete(pipe.gamma, 3), np.delete(first, 3))  # only the reset swarm draws
    low, high = pipe.observation_bounds()
    assert low.shape == (50,) and pipe.observation_labels()[47:] == ["cbf_log10_gamma", "cbf_on", "cbf_paper_condition"]


def test_fixed_gamma_and_no_filter_in_the_control_entries():
    pipe = SwarmPipeline(SwarmConfig.paper_case(1), GapTask(), batch_size=2, gamma=np.array([5.0, np.nan]), condition="paper")
    obs, _ = pipe.reset(seed=0)
    np.testing.assert_allclose(obs[0, :, 47:], [[np.log10(5.0), 1.0, 1.0]] * 20, rtol=1e-6)
    np.testing.assert_array_equal(obs[1, :, 47:], np.zeros((20, 3)))
    assert SwarmPipeline(task=PeriodicTask(), batch_size=1).reset(seed=0)[0].shape[-1] == 47  # off by default elsewhere
    assert SwarmPipeline(task=SourceTask(observe_control=True), batch_size=1).reset(seed=0)[0].shape[-1] == 50
