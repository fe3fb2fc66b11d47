"""The warm start: behaviour cloning of the hand-written field controller into PPO (actor and critic)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")  # the rl extra (a third-party package, not ours)


class _Toy:
    """A VecEnv stand-in for the discounted returns: no normalisation."""


def test_discounted_returns_stop_at_episode_ends():
    from swarm_env.policies.cloning import _discounted_returns

    rewards = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    dones = np.array([[False, False], [True, False], [False, False]])
    out = _discounted_returns(_Toy(), rewards, dones, 0.5)
    # slot 0: the episode ends after step 1 (1 + 0.5 * 1), a new one starts at step 2
    np.testing.assert_allclose(out[:, 0], [1.5, 1.0, 1.0])
    np.testing.assert_allclose(out[:, 1], [0.5, 1.0, 2.0])


def _small_env(steps: int = 30):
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


def test_cloning_fits_the_critic_to_the_teachers_returns():
    import torch
    from stable_baselines3 import PPO

    from swarm_env.policies.cloning import clone_into

    _, venv = _small_env()
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=80, seed=0, device="cpu")
    fitted = clone_into(model, venv, "field", steps=30, iterations=400, seed=0)
    _, venv2 = _small_env()
    untrained = PPO("MlpPolicy", venv2, n_steps=8, batch_size=80, seed=0, device="cpu")
    # with zero iterations the fit only measures: the critic's error before any fitting
    start = clone_into(untrained, venv2, "field", steps=30, iterations=1, learning_rate=1e-12, seed=0)
    assert fitted.value_mse < 0.5 * start.value_mse
    with torch.no_grad():
        assert torch.isfinite(model.policy.predict_values(torch.zeros(1, venv.observation_space.shape[0]))).all()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"warm_start": "expert"}, "warm_start must be one of"),
        ({"warm_start_steps": 0}, "warm_start_steps"),
    ],
)
def test_train_config_rejects_a_bad_warm_start(kwargs, match):
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match=match):
        TrainConfig(**kwargs).validate()


def test_clone_rejects_an_unknown_teacher_and_bad_steps():
    from swarm_env.policies.cloning import clone_into, warm_start_teacher

    with pytest.raises(ValueError, match="warm_start must be one of"):
        warm_start_teacher("expert")
    with pytest.raises(ValueError, match="steps must be an int >= 1"):
        clone_into(None, None, "field", steps=0)


def test_train_records_the_warm_start_and_evaluates_where_it_starts(tmp_path):
    import pandas as pd

    from swarm_env.training import TrainConfig, train

    out = train(TrainConfig(timesteps=1600, num_swarms=1, max_episode_steps=20, n_steps=20, batch_size=80,
                            eval_every=800, eval_episodes=1, eval_gammas=(5.0,), out=str(tmp_path / "run"),
                            progress=False))  # fmt: skip
    info = json.loads((out / "config.json").read_text())
    assert info["warm_start"]["teacher"] == "field"
    assert info["warm_start"]["samples"] > 0
    ev = pd.read_csv(out / "eval.csv")
    assert ev["timesteps"].iloc[0] == 0  # the evaluation of the cloned policy, before PPO
    off = train(TrainConfig(timesteps=400, num_swarms=1, max_episode_steps=20, n_steps=20, batch_size=80,
                            eval_every=0, warm_start=None, out=str(tmp_path / "cold"), progress=False))  # fmt: skip
    assert json.loads((off / "config.json").read_text())["warm_start"] is None
