"""The warm start: behaviour cloning of the hand-written field controller into PPO (actor and critic)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")  # the rl extra (a third-party package, not ours)


class _Toy:
    """A VecEnv stand-in for the discounted returns: no reward normalisation."""


def test_discounted_returns_stop_at_episode_ends():
    from swarm_env.policies.cloning import _discounted_returns

    rewards = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    dones = np.array([[False, False], [True, False], [False, False]])
    out = _discounted_returns(_Toy(), rewards, dones, 0.5)
    # slot 0: the episode ends after step 1 (1 + 0.5 * 1), a new one starts at step 2
    np.testing.assert_allclose(out[:, 0], [1.5, 1.0, 1.0])
    np.testing.assert_allclose(out[:, 1], [0.5, 1.0, 2.0])


def _small_env(steps: int = 30):
    """Two swarms of the gap task behind the filter (gamma 5), episodes of ``steps``, VecNormalize."""
    from stable_baselines3.common.vec_env import VecNormalize

    from swarm_env.config import SwarmConfig
    from swarm_env.rl import RobotSlotVecEnv

    env = RobotSlotVecEnv(2, SwarmConfig.paper_case(1), task="gap", gamma=5.0, residual=True, max_episode_steps=steps)
    env.seed(0)
    return env, VecNormalize(env, gamma=0.99)


def test_cloning_makes_the_policy_act_as_its_teacher_on_new_states():
    from stable_baselines3 import PPO

    from swarm_env.policies.cloning import clone_into

    env, venv = _small_env()
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=80, seed=0, device="cpu")
    obs = venv.reset()
    before, _ = model.predict(obs, deterministic=True)
    result = clone_into(model, venv, "field", steps=30, iterations=400, seed=0)
    assert result.teacher == "field"
    assert result.samples == 30 * env.num_envs
    assert result.mse < 0.01
    # fresh states (the teacher's own start states of another seed), through the same normalisation
    env.seed(7)
    obs = venv.reset()
    raw = venv.get_original_obs()
    after, _ = model.predict(obs, deterministic=True)
    teacher = raw[:, 2:4]
    assert np.mean((after - teacher) ** 2) < 0.1
    assert np.mean((before - teacher) ** 2) > 5 * np.mean((after - teacher) ** 2)


def test_cloning_fits_the_critic_on_complete_returns_only():
    from stable_baselines3 import PPO

    from swarm_env.policies.cloning import clone_into

    # episodes of 200 steps, 60 collected, discount 0.9: a return is complete 3 / (1 - 0.9) = 30 steps
    # before the collection's end, so steps 0-29 of every slot count for the critic
    env, venv = _small_env(steps=200)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=80, seed=0, device="cpu")
    fitted = clone_into(model, venv, "field", steps=60, iterations=400, discount=0.9, seed=0)
    assert fitted.samples == 60 * env.num_envs
    assert fitted.value_samples == 30 * env.num_envs
    _, venv2 = _small_env(steps=200)
    untrained = PPO("MlpPolicy", venv2, n_steps=8, batch_size=80, seed=0, device="cpu")
    # one step at a negligible learning rate: the untrained critic's error on the same returns
    start = clone_into(untrained, venv2, "field", steps=60, iterations=1, learning_rate=1e-12, discount=0.9, seed=0)
    assert fitted.value_mse is not None and start.value_mse is not None
    assert fitted.value_mse < 0.5 * start.value_mse


def test_returns_near_a_cut_do_not_count_for_the_critic():
    from swarm_env.policies.cloning import _far_from_cuts

    terminated = np.zeros((6, 3), dtype=bool)
    cut = np.zeros((6, 3), dtype=bool)
    terminated[2, 0] = True  # slot 0: a true end at step 2, then a new episode up to the collection's end
    cut[3, 1] = True  # slot 1: a time limit at step 3
    cut[-1] = True  # the collection's end cuts every slot
    out = _far_from_cuts(terminated, cut, horizon=3)
    assert out[:, 0].tolist() == [True, True, True, False, False, False]  # steps 3-5: within 3 of the end
    assert out[:, 1].tolist() == [True, False, False, False, False, False]
    assert out[:, 2].tolist() == [True, True, True, False, False, False]


def test_returns_are_normalised_as_the_learner_sees_them():
    from swarm_env.policies.cloning import _discounted_returns

    class Halving:
        def normalize_reward(self, r):
            return r / 2

    out = _discounted_returns(Halving(), np.array([[2.0], [2.0]]), np.zeros((2, 1), dtype=bool), 0.5)
    np.testing.assert_allclose(out[:, 0], [1.5, 1.0])


def test_sac_clones_its_actor_inside_the_squashing_range():
    from stable_baselines3 import SAC

    from swarm_env.policies.cloning import clone_into

    env, venv = _small_env()
    model = SAC("MlpPolicy", venv, batch_size=64, learning_starts=0, seed=0, device="cpu")
    result = clone_into(model, venv, "field", steps=20, iterations=300, seed=0)
    assert result.value_mse is None  # no critic fitted
    assert result.value_samples == 0
    assert result.mse < 0.02
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(act, np.clip(venv.get_original_obs()[:, 2:4], -0.999, 0.999), atol=0.3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"warm_start": "expert"}, "warm_start must be one of"),
        ({"warm_start_steps": 0}, "warm_start_steps"),
        ({"warm_start": None, "warm_start_steps": 10}, "warm_start_steps is set but warm_start is None"),
        ({"target_kl": float("inf")}, "target_kl must be a finite number"),
    ],
)
def test_train_config_rejects_a_bad_warm_start(kwargs, match):
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match=match):
        TrainConfig(**kwargs).validate()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"steps": 0}, "steps must be an int >= 1"),
        ({"iterations": 0}, "iterations must be an int >= 1"),
        ({"batch_size": 0}, "batch_size must be an int >= 1"),
        ({"learning_rate": 0.0}, "learning_rate must be a finite number > 0"),
        ({"discount": 1.0}, r"discount must be in \(0, 1\)"),
    ],
)
def test_clone_rejects_bad_arguments_by_name(kwargs, match):
    from swarm_env.policies.cloning import clone_into

    with pytest.raises(ValueError, match=match):
        clone_into(None, None, "field", **{"steps": 5, **kwargs})


def test_an_unknown_teacher_is_refused():
    from swarm_env.policies.cloning import warm_start_teacher

    with pytest.raises(ValueError, match="warm_start must be one of"):
        warm_start_teacher("expert")


def test_train_records_the_warm_start_and_evaluates_where_it_starts(tmp_path):
    import pandas as pd

    from swarm_env.training import TrainConfig, train

    out = train(
        TrainConfig(
            timesteps=1600,
            num_swarms=1,
            max_episode_steps=20,
            n_steps=20,
            batch_size=80,
            eval_every=800,
            eval_episodes=1,
            eval_gammas=(1.0,),
            out=str(tmp_path / "run"),
            progress=False,
        )
    )  # fmt: skip (gamma 1: where dock docks, not the convoy)
    info = json.loads((out / "config.json").read_text())
    assert info["warm_start"]["teacher"] == "dock"  # the gap task's default: the critic fitted to dock's returns
    assert info["train"]["residual_to"] == "dock" and info["train"]["observe_situation"] is True
    assert info["warm_start"]["samples"] > 0
    ev = pd.read_csv(out / "eval.csv")
    assert ev["timesteps"].iloc[0] == 0  # the evaluation of the cloned policy, before PPO
    assert info["warm_start"]["robot_steps"] == info["warm_start"]["samples"]
    off = train(TrainConfig(timesteps=800, num_swarms=1, max_episode_steps=20, n_steps=20, batch_size=80,
                            eval_every=400, eval_episodes=1, eval_gammas=(5.0,), warm_start=None,
                            out=str(tmp_path / "cold"), progress=False))  # fmt: skip
    assert json.loads((off / "config.json").read_text())["warm_start"] is None
    assert pd.read_csv(off / "eval.csv")["timesteps"].iloc[0] == 0  # the zero residual's evaluation too
