"""The control spec (one set of keyword names in every front end) and the one rollout loop."""

import gymnasium
import numpy as np
import pytest

import swarm_env
from swarm_env import ControlSpec, SwarmConfig, SwarmPipeline
from swarm_env.gym_env import SwarmCBFEnv, SwarmCBFVectorEnv
from swarm_env.policies import Controller, RandomPolicy
from swarm_env.rl import RobotSlotVecEnv
from swarm_env.rollout import EpisodeStats, controller_actions, rollout
from swarm_env.wrappers import CBFSafetyFilter


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"gamma": 0.0}, ValueError, "gamma must be a finite number > 0"),
        ({"gamma": [1.0, np.inf]}, ValueError, "NaN for swarms without the filter"),
        ({"gamma": float("nan")}, ValueError, "gamma must be a finite number > 0, or None for no filter, got nan"),
        ({"gamma": "5"}, TypeError, "gamma must be a number"),
        ({"gamma": True}, TypeError, "gamma must be a number"),
        ({"gamma": [[1.0]]}, ValueError, "one value per swarm"),
        ({"gamma": [1.0, -2.0]}, ValueError, "gamma must be > 0 and finite"),
        ({"condition": "exact"}, ValueError, "condition must be one of"),
        ({"backend": "osqp"}, ValueError, "backend must be one of"),
        ({"action_scale": 0}, ValueError, "action_scale must be a finite number"),
        ({"action_scale": "32"}, TypeError, "action_scale must be a number"),
        ({"residual": 1}, TypeError, "residual must be a bool"),
        ({"intervention_penalty": -1.0}, ValueError, "intervention_penalty must be >= 0"),
        ({"intervention_penalty": 1.0}, ValueError, "needs the safety filter"),
        ({"gamma": 5.0, "filter_options": {"relaxation": 1.0}}, TypeError, "relaxation_weight"),
    ],
)
def test_control_spec_refuses_bad_values_naming_the_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        ControlSpec(**kwargs)


def test_control_spec_is_frozen_and_replace_validates_again():
    spec = ControlSpec(gamma=5, condition="paper")
    assert spec.gamma == 5.0 and isinstance(spec.gamma, float)
    with pytest.raises(AttributeError):
        spec.gamma = 1.0  # type: ignore[misc]
    assert spec.replace(gamma=None).filtered is False
    with pytest.raises(ValueError, match="condition must be one of"):
        spec.replace(condition="exact")
    assert ControlSpec(gamma=np.array(5.0), residual=np.array(True)).gamma == 5.0  # 0-d arrays, as before
    per_swarm = ControlSpec(gamma=[1.0, np.nan], condition=["paper", "sampled"], residual=np.array([True, False]))
    assert per_swarm.filtered and per_swarm.describe()["gamma"][0] == 1.0


FRONT_ENDS = {
    "parallel": lambda **kw: swarm_env.parallel_env(**kw),
    "gym": lambda **kw: SwarmCBFEnv(**kw),
    "gym_vector": lambda **kw: SwarmCBFVectorEnv(num_envs=2, **kw),
    "robot_slots": lambda **kw: RobotSlotVecEnv(num_swarms=2, **kw),
    "pipeline": lambda **kw: SwarmPipeline(**kw),
}


@pytest.mark.parametrize("name", sorted(FRONT_ENDS))
def test_every_front_end_takes_the_same_control_keywords(name):
    kw = {"gamma": 2.0, "condition": "paper", "action_scale": 16.0, "residual": True, "intervention_penalty": 0.5}
    made = FRONT_ENDS[name](**kw)
    control = made.control
    assert (control.gamma, control.condition, control.action_scale, control.residual, control.intervention_penalty) == (
        2.0,
        "paper",
        16.0,
        True,
        0.5,
    )
    spec = ControlSpec(gamma=3.0, backend="exact")
    assert FRONT_ENDS[name](control=spec).control is spec
    with pytest.raises(TypeError, match="Did you mean 'condition'"):
        FRONT_ENDS[name](conditon="paper")


@pytest.mark.parametrize(
    "make",
    [
        lambda: gymnasium.make("SwarmCBF-v0", cbf_condition="paper"),
        lambda: SwarmCBFVectorEnv(num_envs=1, cbf_condition="paper"),
        lambda: RobotSlotVecEnv(num_swarms=1, cbf_condition="paper"),
        lambda: SwarmPipeline(gamma=1.0, cbf_condition="paper"),
    ],
)
def test_the_former_cbf_condition_keyword_still_works_with_a_deprecation_warning(make):
    with pytest.warns(DeprecationWarning, match="cbf_condition= is renamed condition="):
        env = make()
    pipeline = env.unwrapped.pipeline if hasattr(env, "unwrapped") else getattr(env, "pipeline", env)
    assert pipeline.control.condition == "paper"


def test_giving_a_keyword_and_its_former_name_is_an_error():
    with pytest.raises(TypeError, match="not both"), pytest.warns(DeprecationWarning):
        SwarmCBFEnv(condition="paper", cbf_condition="sampled")


def test_parallel_env_max_steps_is_renamed_max_episode_steps():
    with pytest.warns(DeprecationWarning, match="max_episode_steps"):
        old = swarm_env.parallel_env(n_robots=4, max_steps=3)
    new = swarm_env.parallel_env(n_robots=4, max_episode_steps=3)
    for env in (old, new):
        assert env.pipeline.max_episode_steps == 3 and env.config.max_steps == 3
        env.reset(seed=0)
        steps = 0
        while env.agents:
            env.step({a: np.zeros(2) for a in env.agents})
            steps += 1
        assert steps == 3


def test_train_config_former_cbf_condition_name_warns():
    from swarm_env.training import TrainConfig

    with pytest.warns(DeprecationWarning, match="renamed condition"):
        cfg = TrainConfig(cbf_condition="paper")
    assert cfg.condition == "paper"
    with pytest.raises(ValueError, match="case must be 1, 2 or 3"):
        TrainConfig(case=4).validate()


def test_parallel_env_gamma_is_the_wrapper_bit_for_bit():
    direct = swarm_env.parallel_env(gamma=5.0, condition="paper")
    wrapped = CBFSafetyFilter(swarm_env.parallel_env(), gamma=5.0, condition="paper")
    policy = swarm_env.BaseModelPolicy()
    (o1, i1), (o2, i2) = direct.reset(seed=3), wrapped.reset(seed=3)
    for _ in range(30):
        o1, _, _, _, i1 = direct.step(policy(o1, i1))
        o2, _, _, _, i2 = wrapped.step(policy(o2, i2))
    assert np.array_equal(direct.state(), wrapped.unwrapped.state())
    assert np.array_equal(i1["robot_3"]["cbf"]["u_safe"], i2["robot_3"]["cbf"]["u_safe"])
    assert i1["robot_3"]["cbf"]["status"] == i2["robot_3"]["cbf"]["status"]
    with pytest.raises(ValueError, match="already has a safety filter"):
        CBFSafetyFilter(swarm_env.parallel_env(gamma=5.0), gamma=5.0)


def test_config_resolve_takes_a_case_a_config_or_none():
    assert SwarmConfig.resolve(2).n_robots == 36
    assert SwarmConfig.resolve(None) == SwarmConfig.paper_case(1)
    assert SwarmConfig.resolve(SwarmConfig.paper_case(3), n_robots=6).n_robots == 6
    with pytest.raises(TypeError, match="config must be a SwarmConfig, a paper case"):
        SwarmConfig.resolve("case1")
    with pytest.raises(ValueError, match="case must be 1, 2 or 3"):
        SwarmConfig.resolve(7)


# ----------------------------------------------------------------------------- the rollout loop
def test_rollout_steps_the_base_model_exactly_as_a_hand_written_loop():
    """A base-model controller acts with zeros in residual mode: the same bits as stepping with the
    reference action (which is how the per-agent front ends run the paper's controller)."""
    cfg = SwarmConfig.paper_case(1)
    loop = SwarmPipeline(cfg, "periodic", batch_size=3, gamma=5.0)
    obs, infos = loop.reset(seed=4)
    for _ in range(40):
        obs, _, _, _, infos = loop.step(infos.robot["reference_action"])
    pipe = SwarmPipeline(cfg, "periodic", batch_size=3, gamma=5.0, residual=True)
    pipe.reset(seed=4)
    act = controller_actions([Controller("base")] * 3, pipe.n_robots)
    assert not act.needs_observations
    assert rollout(pipe, act, 40) == 40
    assert np.array_equal(pipe.state(), loop.state())


def test_rollout_calls_each_policy_once_per_step_on_its_own_swarms_and_checks_shapes():
    calls = []

    def half(obs):
        calls.append(obs.shape[0])
        return np.full((obs.shape[0], obs.shape[1], 2), 0.5)

    pipe = SwarmPipeline(batch_size=3, residual=np.array([True, False, True]))
    pipe.reset(seed=0)
    act = controller_actions([Controller("b"), Controller("p", half), Controller("b2")], pipe.n_robots)
    seen = []
    rollout(pipe, act, 5, observe=True, on_step=lambda r: seen.append(r.transition.u_nominal[1, 0].copy()))
    assert calls == [1] * 5
    assert np.array_equal(seen[-1], [16.0, 16.0])  # 0.5 action units of 32 N
    single = SwarmPipeline()
    single.reset(seed=0)
    bad = controller_actions([Controller("p", lambda obs: np.zeros((1, 2)))], single.n_robots)
    with pytest.raises(ValueError, match="expected \\(swarms, robots, 2\\)"):
        rollout(single, bad, 1, observe=True)
    with pytest.raises(ValueError, match="until_done needs rewards=True"):
        rollout(pipe, act, 1, until_done=True)
    with pytest.raises(ValueError, match="steps must be an int >= 0"):
        rollout(pipe, act, -1)


def test_rollout_until_done_stops_when_every_episode_ended_and_stats_count_active_swarms():
    pipe = SwarmPipeline(batch_size=2, max_episode_steps=7)
    obs, infos = pipe.reset(seed=0)
    stats = EpisodeStats(2)
    stats.reset(None, infos.swarm["min_distance"])
    act = controller_actions([Controller("r", RandomPolicy(1))] * 2, pipe.n_robots)
    n = rollout(
        pipe, act, 50, rewards=True, observe=True, obs=obs, until_done=True,
        on_step=lambda r: stats.update(r.rewards, r.infos, r.active),
    )  # fmt: skip
    assert n == 7
    assert stats.summary(0)["length"] == 7 and stats.summary(1)["length"] == 7


def test_random_policy_restarts_its_stream_on_reset():
    policy = RandomPolicy([0, 1])
    obs = np.zeros((2, 3, 47), np.float32)
    first = policy(obs)
    policy.reset()
    assert np.array_equal(policy(obs), first)
    assert np.all(np.abs(first) <= 1.0)


def test_evaluate_takes_the_swarm_of_another_paper_case():
    from swarm_env.evaluation.episodes import evaluate

    df = evaluate({"base": "base"}, task="periodic", gammas=[None], episodes=1, max_episode_steps=3, config=2)
    assert len(df) == 1 and df["collisions"].iloc[0] >= 0
    with pytest.raises(FileNotFoundError, match="no run folder or model at"):
        evaluate({"ppo": "no/such/run"}, episodes=1, max_episode_steps=1)


def test_parallel_env_step_before_reset_says_so():
    env = swarm_env.parallel_env(n_robots=4)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({})


def test_the_sweep_takes_condition_and_its_former_name():
    from swarm_env.evaluation import frequency_sweep, paper_controllers

    kw = {"case": 1, "omegas": [3.0], "trials": 1, "progress": False, "min_time": 2.1, "min_periods": 1}
    new = frequency_sweep(paper_controllers([5.0]), condition="sampled", **kw)
    with pytest.warns(DeprecationWarning, match="cbf_condition= is renamed condition="):
        old = frequency_sweep(paper_controllers([5.0]), cbf_condition="sampled", **kw)
    assert new.rows["condition"].tolist() == old.rows["condition"].tolist() == ["sampled"]
    assert new.rows["rho_Tf"].tolist() == old.rows["rho_Tf"].tolist()
    with pytest.raises(ValueError, match="condition must be one of"):
        frequency_sweep(paper_controllers([5.0]), condition="exact", **kw)


def test_evaluation_plot_labels_every_gamma_and_the_unfiltered_runs():
    import pandas as pd

    from swarm_env.evaluation.episodes import EVALUATION_COLUMNS, plot_evaluation

    rows = [
        {"controller": "base", "gamma": g, "condition": "sampled", "episode": 0, "return": 1.0, "success": 0.5,
         "collisions": 0, "min_distance": 0.9, "interventions": 0.1, "fragmented": False}
        for g in (None, 0.5, 5.0, 20.0)
    ]  # fmt: skip
    fig = plot_evaluation(pd.DataFrame(rows, columns=EVALUATION_COLUMNS))
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["no filter", "0.5", "5", "20"]


def test_a_refused_control_change_leaves_the_pipeline_as_it_was():
    pipe = SwarmPipeline(batch_size=3, gamma=5.0, action_scale=16.0)
    before = pipe.control
    with pytest.raises(ValueError, match="gamma must be one value or one per swarm"):
        pipe.apply_control(pipe.control.replace(gamma=[1.0, 2.0], action_scale=8.0, residual=True))
    assert pipe.control is before
    assert (pipe.action_scale, bool(pipe.residual.any())) == (16.0, False)
    assert np.array_equal(pipe.gamma, [5.0, 5.0, 5.0])
    assert SwarmCBFEnv().backend == "exact"


def test_rollout_observes_for_a_controller_that_needs_observations():
    pipe = SwarmPipeline(batch_size=1)
    pipe.reset(seed=0)
    act = controller_actions([Controller("r", RandomPolicy(0))], pipe.n_robots)
    assert rollout(pipe, act, 3) == 3  # observe is taken from act.needs_observations
