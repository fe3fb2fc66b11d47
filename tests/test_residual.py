"""A policy trained as a correction to a hand-written controller (TrainConfig.residual_to)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")  # the rl extra (a third-party package, not ours)

from swarm_env.config import SwarmConfig
from swarm_env.policies import ConvoyPolicy
from swarm_env.rl import RobotSlotVecEnv


def _env(steps=50, gamma=None):
    env = RobotSlotVecEnv(2, SwarmConfig.paper_case(1), task="gap", gamma=gamma, residual=False, max_episode_steps=steps)
    env.seed(0)
    return env


def test_the_wrapper_adds_the_teacher_at_the_observation_each_action_answers():
    from swarm_env.policies.residual import teacher_vec_env

    env = _env(steps=2)
    sent = []
    inner_step = env.step_async
    env.step_async = lambda actions: (sent.append(np.array(actions)), inner_step(actions))[1]
    venv = teacher_vec_env(env, "convoy")
    obs = venv.reset()
    resets = 0
    for k in range(5):  # episodes of 2 steps: the auto-reset's new observation drives the next action
        correction = np.full((env.num_envs, 2), 0.125)
        expected = ConvoyPolicy()(obs) + correction
        obs, _, dones, _ = venv.step(correction)
        np.testing.assert_allclose(sent[k], expected, atol=1e-12)
        resets += int(dones.all())
    assert resets == 2


def test_the_wrapper_refuses_a_step_before_reset_and_is_found_through_vecnormalize():
    from stable_baselines3.common.vec_env import VecNormalize

    from swarm_env.policies.residual import teacher_vec_env, wrapped_teacher

    venv = teacher_vec_env(_env(), "field")
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step_async(np.zeros((venv.num_envs, 2)))
    assert wrapped_teacher(VecNormalize(venv)) == "field"
    assert wrapped_teacher(VecNormalize(_env())) is None


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from swarm_env.training import TrainConfig, train

    out = tmp_path_factory.mktemp("residual") / "run"
    cfg = TrainConfig(timesteps=2560, num_swarms=2, n_steps=64, batch_size=640, eval_every=0, out=str(out), progress=False,
                      residual=False, residual_to="convoy", warm_start="convoy", warm_start_steps=40)  # fmt: skip
    return train(cfg)


def test_a_run_records_its_teacher_and_its_warm_start_fits_a_zero_correction(run):
    info = json.loads((run / "config.json").read_text())
    assert info["train"]["residual_to"] == "convoy"
    assert info["warm_start"]["teacher"] == "convoy"
    assert info["warm_start"]["mse"] < 1e-4  # the correction's target is 0 (the env adds the convoy itself)


def test_a_loaded_run_acts_as_the_teacher_plus_its_correction(run):
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.policies import load_policy

    policy = load_policy(run)
    assert policy.residual_to == "convoy" and not policy.residual
    pipe = SwarmPipeline(batch_size=2, task="gap", gamma=5.0)
    obs, _ = pipe.reset(seed=3)
    mean, var, clip, eps = policy._norm
    x = np.clip((obs.astype(np.float64)[..., : mean.shape[-1]] - mean) / np.sqrt(var + eps), -clip, clip)
    np.testing.assert_allclose(policy(obs), policy.model(x.astype(np.float32)) + ConvoyPolicy()(obs), atol=1e-6)


def test_a_run_folders_own_model_zip_loads_with_its_teacher(run):
    from swarm_env.policies import RunPolicy, load_policy

    policy = load_policy(run / "model.zip")
    assert isinstance(policy, RunPolicy) and policy.residual_to == "convoy"


def test_the_cli_warm_start_follows_residual_to_and_a_mismatch_is_named(tmp_path, capsys):
    import argparse

    from swarm_env import cli
    from swarm_env.cli.train import _warm_start

    assert _warm_start(argparse.Namespace(warm_start=None, residual_to="field")) == "field"
    assert _warm_start(argparse.Namespace(warm_start=None, residual_to="none")) == "convoy"
    assert _warm_start(argparse.Namespace(warm_start="none", residual_to="convoy")) is None
    with pytest.raises(SystemExit) as exc:
        cli.main(["train", "--residual-to", "convoy", "--warm-start", "field", "--out", str(tmp_path / "a")])
    assert exc.value.code == 2
    assert "--warm-start must be none or the --residual-to controller (convoy)" in capsys.readouterr().err


def test_residual_to_is_checked():
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match="residual_to must be one of"):
        TrainConfig(residual_to="scatter").validate()
    with pytest.raises(ValueError, match="warm_start must be None or the residual_to controller"):
        TrainConfig(residual_to="convoy", warm_start="field").validate()
    TrainConfig(residual_to="convoy", warm_start=None).validate()
    from swarm_env.policies.base import teacher_policy
    from swarm_env.policies.residual import PlusTeacher, teacher_vec_env

    for make in (teacher_policy, lambda name: PlusTeacher(ConvoyPolicy(), name), lambda name: teacher_vec_env(_env(), name)):
        with pytest.raises(ValueError, match="a hand-written teacher is one of"):
            make("scatter")
