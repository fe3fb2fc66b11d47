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


def test_a_correction_scale_bounds_what_the_policy_adds():
    from swarm_env.policies.residual import PlusTeacher, teacher_vec_env

    env = _env(steps=5)
    sent = []
    inner_step = env.step_async
    env.step_async = lambda actions: (sent.append(np.array(actions)), inner_step(actions))[1]
    venv = teacher_vec_env(env, "convoy", scale=0.25)
    obs = venv.reset()
    big = np.tile([3.0, -0.5], (env.num_envs, 1))  # beyond the action space on x: clipped to 1 first
    venv.step(big)
    np.testing.assert_allclose(sent[0], ConvoyPolicy()(obs) + 0.25 * np.array([1.0, -0.5]), atol=1e-12)
    plus = PlusTeacher(lambda o: np.full((*o.shape[:-1], 2), -2.0), "convoy", 0.25)
    batch = obs.reshape(env.num_envs // 20, 20, -1)
    np.testing.assert_allclose(plus(batch), ConvoyPolicy()(batch) - 0.25, atol=1e-12)


@pytest.mark.parametrize("scale", [0, -0.5, float("nan"), float("inf"), True, "0.3"])
def test_a_bad_correction_scale_is_named(scale):
    from swarm_env.policies.residual import PlusTeacher
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match="correction_scale must be a number > 0"):
        TrainConfig(correction_scale=scale).validate()
    with pytest.raises(ValueError, match="correction_scale must be a number > 0"):
        PlusTeacher(ConvoyPolicy(), "convoy", scale)


def test_a_correction_scale_needs_a_controller_to_correct(capsys, tmp_path):
    from swarm_env import cli
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match="correction_scale bounds the correction added to the residual_to controller"):
        TrainConfig(residual_to=None, correction_scale=0.5).validate()
    with pytest.raises(SystemExit):
        cli.main(["train", "--residual-to", "none", "--correction-scale", "0.5", "--timesteps", "64", "--num-swarms", "1",
                  "--eval-every", "0", "--out", str(tmp_path / "never-written")])  # fmt: skip
    assert not (tmp_path / "never-written").exists()
    err = capsys.readouterr().err
    assert "--correction-scale bounds the correction added to the --residual-to controller" in err
    assert "without one (--residual-to none) it must stay 0.3 (got 0.5)" in err
    TrainConfig(residual_to=None).validate()  # the default scale: nothing to scale, nothing to refuse
    assert TrainConfig(residual_to="convoy").resolved().correction_scale == 0.3
    assert TrainConfig().resolved().correction_scale == 0.1  # dock's, the gap task's default controller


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
    assert info["teacher"] == {"name": "convoy", "params": {"ahead_stop": 0.9, "ahead_free": 1.0, "wait_full": 1.2,
                               "wait_stop": 1.35, "wall": 1.0, "rejoin_start": 1.15, "rejoin_full": 1.35,
                               "backoff": 0.5, "backoff_full": 0.8, "clear_stop": 0.9, "clear_free": 1.1}}  # fmt: skip


def test_a_run_saved_before_a_convoy_rule_keeps_its_convoy(run, tmp_path):
    import shutil

    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.policies import load_policy
    from swarm_env.policies.teachers import teacher_policy

    gates = {"ahead_stop": 0.9, "ahead_free": 1.0, "wait_full": 1.2, "wait_stop": 1.35, "wall": 1.0}
    assert teacher_policy("convoy", gates).rejoin_start is None  # a record of then: the gates alone
    assert teacher_policy("convoy", gates).backoff is None
    assert teacher_policy("convoy").rejoin_start == 1.15  # no record asked for: today's convoy
    rejoin = teacher_policy("convoy", {**gates, "rejoin_start": 1.15, "rejoin_full": 1.35})  # before the back-off
    assert (rejoin.rejoin_start, rejoin.backoff, teacher_policy("convoy").backoff) == (1.15, None, 0.5)
    backoff = {**gates, "rejoin_start": 1.15, "rejoin_full": 1.35, "backoff": 0.5, "backoff_full": 0.8}
    assert (rejoin.clear_stop, teacher_policy("convoy", backoff).clear_stop, teacher_policy("convoy").clear_stop) == (
        None, None, 0.9)  # fmt: skip

    def state(spacing):
        grid = np.stack(np.meshgrid(-3.0 - spacing * np.arange(5), spacing * (np.arange(4) - 1.5)), -1).reshape(1, 20, 2)
        return SwarmPipeline(batch_size=1, task="gap", gamma=5.0).reset(positions=grid)[0]

    no_clear = {"clear_stop": None, "clear_free": None}
    gates_only = ConvoyPolicy(rejoin_start=None, rejoin_full=None, backoff=None, backoff_full=None, **no_clear)
    no_backoff = ConvoyPolicy(backoff=None, backoff_full=None, **no_clear)
    rejoined = {**gates, "rejoin_start": 1.15, "rejoin_full": 1.35}
    now = load_policy(run)
    cases = (  # (the record, the convoy it stands for, a state that tells that convoy from today's)
        ({"name": "convoy", "params": gates}, gates_only, state(1.3)),  # 1.3 m apart: rejoining
        (None, gates_only, state(1.3)),  # None: saved before the teacher was recorded
        ({"name": "convoy", "params": rejoined}, no_backoff, state(0.85)),  # 0.85 m apart: backing off
        ({"name": "convoy", "params": backoff}, ConvoyPolicy(**no_clear), state(1.0)),  # 1 m apart: keeping clear
    )
    for k, (teacher, then, obs) in enumerate(cases):
        copy = tmp_path / f"run-{k}"
        shutil.copytree(run, copy)
        info = json.loads((copy / "config.json").read_text())
        info["teacher"] = teacher
        (copy / "config.json").write_text(json.dumps(info))
        assert not np.allclose(then(obs), ConvoyPolicy()(obs))  # the state tells the two convoys apart
        correction = now(obs) - ConvoyPolicy()(obs)
        np.testing.assert_allclose(load_policy(copy)(obs), then(obs) + correction, atol=1e-5)


def test_a_loaded_run_uses_its_recorded_teacher_and_correction_scale(run, tmp_path):
    import shutil

    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.policies import load_policy

    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    info = json.loads((copy / "config.json").read_text())
    params = {**info["teacher"]["params"], "ahead_stop": 0.85, "ahead_free": 0.95}
    trained_scale = info["train"]["correction_scale"]
    assert trained_scale == 0.3  # the default
    info["teacher"]["params"], info["train"]["correction_scale"] = params, 0.75
    (copy / "config.json").write_text(json.dumps(info))
    policy, trained = load_policy(copy), load_policy(run)
    obs, _ = SwarmPipeline(batch_size=2, task="gap", gamma=5.0).reset(seed=4)
    correction = (trained(obs) - ConvoyPolicy()(obs)) / trained_scale
    assert not np.allclose(ConvoyPolicy(**params)(obs), ConvoyPolicy()(obs))  # the state tells the two convoys apart
    np.testing.assert_allclose(policy(obs), ConvoyPolicy(**params)(obs) + 0.75 * correction, atol=1e-5)


def test_a_loaded_run_acts_as_the_teacher_plus_its_correction(run):
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.policies import load_policy

    policy = load_policy(run)
    assert policy.residual_to == "convoy" and not policy.residual
    pipe = SwarmPipeline(batch_size=2, task="gap", gamma=5.0)
    obs, _ = pipe.reset(seed=3)
    mean, var, clip, eps = policy._norm
    x = np.clip((obs.astype(np.float64)[..., : mean.shape[-1]] - mean) / np.sqrt(var + eps), -clip, clip)
    net = np.clip(policy.model(x.astype(np.float32)), -1.0, 1.0)
    np.testing.assert_allclose(policy(obs), ConvoyPolicy()(obs) + 0.3 * net, atol=1e-6)  # the default correction_scale


def test_a_run_folders_own_model_zip_loads_with_its_teacher(run):
    from swarm_env.policies import RunPolicy, load_policy

    policy = load_policy(run / "model.zip")
    assert isinstance(policy, RunPolicy) and policy.residual_to == "convoy"


def test_the_warm_start_follows_residual_to_and_a_mismatch_is_named(tmp_path, capsys):
    import dataclasses

    from swarm_env import cli
    from swarm_env.training import TrainConfig

    assert TrainConfig(residual_to="field").resolved_warm_start() == "field"  # "auto": the controller corrected
    assert TrainConfig(residual_to=None).resolved_warm_start() == "convoy"
    assert TrainConfig(residual_to="convoy", warm_start=None).resolved_warm_start() is None
    TrainConfig(residual_to="field").validate()
    dataclasses.replace(TrainConfig(), residual_to="field").validate()  # "auto" follows a replaced residual_to
    with pytest.raises(SystemExit) as exc:
        cli.main(["train", "--residual-to", "convoy", "--warm-start", "field", "--timesteps", "64", "--num-swarms", "1",
                  "--out", str(tmp_path / "a")])  # fmt: skip
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--warm-start must be the --residual-to controller ('convoy') or none, got 'field'" in err
    assert "(set --residual-to none to clone 'field')" in err
    for bad in ("0", "-1", "nan"):
        with pytest.raises(SystemExit):
            cli.main(["train", "--correction-scale", bad, "--timesteps", "64", "--num-swarms", "1", "--out", str(tmp_path / "b")])
        assert "--correction-scale must be a number > 0" in capsys.readouterr().err


def test_residual_to_is_checked():
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match="residual_to must be one of"):
        TrainConfig(residual_to="scatter").validate()
    with pytest.raises(ValueError, match="warm_start must be the residual_to controller"):
        TrainConfig(residual_to="convoy", warm_start="field").validate()
    TrainConfig(residual_to="convoy", warm_start=None).validate()
    from swarm_env.policies.residual import PlusTeacher, teacher_vec_env
    from swarm_env.policies.teachers import teacher_policy

    for make in (teacher_policy, lambda name: PlusTeacher(ConvoyPolicy(), name), lambda name: teacher_vec_env(_env(), name)):
        with pytest.raises(ValueError, match="a hand-written teacher is one of"):
            make("scatter")


def _penalized_env(penalty):
    env = RobotSlotVecEnv(2, SwarmConfig.paper_case(1), task="gap", gamma=0.5, intervention_penalty=penalty, max_episode_steps=50)
    env.seed(0)
    return env


def test_the_penalty_beyond_the_teacher_spares_the_teachers_own_filter_changes():
    from swarm_env.policies.residual import teacher_vec_env

    # at gamma 0.5 the filter changes most of the convoy's inputs: with a zero correction the robots get the
    # convoy's action alone, so a penalty beyond the teacher's is 0 and the rewards are the unpenalized ones
    plain, beyond, full = (
        teacher_vec_env(_penalized_env(p), "convoy", penalty_beyond_teacher=b)
        for p, b in ((0.0, False), (50.0, True), (50.0, False))
    )
    for venv in (plain, beyond, full):
        venv.reset()
    zero = np.zeros((plain.num_envs, 2))
    changed = 0.0
    for _ in range(30):
        _, r_plain, _, info = plain.step(zero)
        _, r_beyond, _, _ = beyond.step(zero)
        _, r_full, _, _ = full.step(zero)
        np.testing.assert_array_equal(r_beyond, r_plain)
        changed += float((r_plain - r_full).sum())
    assert changed > 1.0  # the full penalty does charge the teacher's own changes (else the test proves nothing)


def test_the_penalty_beyond_the_teacher_charges_what_the_correction_adds():
    from swarm_env.policies.residual import teacher_vec_env

    plain = teacher_vec_env(_penalized_env(0.0), "convoy", scale=1.0)
    beyond = teacher_vec_env(_penalized_env(50.0), "convoy", scale=1.0, penalty_beyond_teacher=True)
    plain.reset()
    obs = beyond.reset()
    # a correction straight at the nearest neighbour: the filter takes more of it away than of the convoy's
    k = 4
    towards = obs[:, k : k + 2] / np.maximum(np.linalg.norm(obs[:, k : k + 2], axis=-1, keepdims=True), 1e-9)
    pipe = beyond.venv.pipeline
    own = ConvoyPolicy()(obs).reshape(2, 20, 2)
    sent = own + np.clip(towards, -1.0, 1.0).reshape(2, 20, 2)
    excess = np.maximum(pipe.intervention(sent) - pipe.intervention(own), 0.0).reshape(-1)
    full = pipe.intervention(sent).reshape(-1)
    _, r_plain, _, _ = plain.step(towards)
    _, r_beyond, _, _ = beyond.step(towards)
    np.testing.assert_allclose(r_plain - r_beyond, 50.0 * excess, rtol=1e-5, atol=1e-3)  # float32 rewards
    assert excess.sum() > 0.0
    assert excess.sum() < full.sum()  # the convoy's own share is not charged


def test_the_penalty_beyond_the_teacher_holds_across_auto_resets_and_under_vecnormalize():
    from stable_baselines3.common.vec_env import VecNormalize

    from swarm_env.control import GammaRange
    from swarm_env.policies.residual import teacher_vec_env

    def venv(penalty, beyond):
        env = RobotSlotVecEnv(2, SwarmConfig.paper_case(1), task="gap", gamma=GammaRange(0.5, 20.0), intervention_penalty=penalty,
                              max_episode_steps=7)  # fmt: skip
        env.seed(3)
        return VecNormalize(teacher_vec_env(env, "convoy", penalty_beyond_teacher=beyond), norm_obs=True, norm_reward=False)

    plain, beyond = venv(0.0, False), venv(50.0, True)
    plain.reset()
    beyond.reset()
    zero = np.zeros((plain.num_envs, 2))
    resets = 0
    for _ in range(20):  # episodes of 7 steps: every reward after an auto-reset answers the new episode's state
        _, r_plain, dones, _ = plain.step(zero)
        _, r_beyond, _, _ = beyond.step(zero)
        np.testing.assert_array_equal(r_beyond, r_plain)
        resets += int(dones.all())
    assert resets == 2


def test_the_penalty_reference_is_checked_and_used_once():
    env = _penalized_env(50.0)
    env.reset()
    with pytest.raises(ValueError, match=r"penalty reference actions must have shape \(40, 2\)"):
        env.set_penalty_reference(np.zeros((40, 3)))
    with pytest.raises(ValueError, match="penalty reference actions must be finite"):
        env.set_penalty_reference(np.full((40, 2), np.nan))
    a = np.full((40, 2), 0.5)
    env.set_penalty_reference(a)
    env.step(a)
    assert env._reference is None  # the next step is penalized in full again unless a reference is set anew
    env.set_penalty_reference(a)
    env.reset()
    assert env._reference is None  # nor does a reference set before a reset answer the new episodes


def test_penalty_beyond_teacher_needs_a_controller_a_penalty_and_a_slot_vec_env(capsys, tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from swarm_env import cli
    from swarm_env.policies.residual import teacher_vec_env
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match="penalty_beyond_teacher needs a residual_to controller and an intervention_penalty"):
        TrainConfig(residual_to=None, warm_start=None, penalty_beyond_teacher=True).validate()
    with pytest.raises(ValueError, match=r"intervention_penalty=0\.0"):
        TrainConfig(intervention_penalty=0.0, penalty_beyond_teacher=True).validate()
    with pytest.raises(ValueError, match="penalty_beyond_teacher must be True or False"):
        TrainConfig(penalty_beyond_teacher="yes").validate()
    with pytest.raises(ValueError, match="penalty_beyond_teacher needs the safety filter"):
        TrainConfig(gamma=None, penalty_beyond_teacher=True).validate()
    TrainConfig(penalty_beyond_teacher=True).validate()
    with pytest.raises(SystemExit):
        cli.main(["train", "--penalty-beyond-teacher", "--gamma", "none", "--timesteps", "64", "--num-swarms", "1",
                  "--eval-every", "0", "--out", str(tmp_path / "never-written")])  # fmt: skip
    assert "--penalty-beyond-teacher needs the safety filter" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["train", "--penalty-beyond-teacher", "--intervention-penalty", "0", "--timesteps", "64", "--num-swarms",
                  "1", "--eval-every", "0", "--out", str(tmp_path / "never-written")])  # fmt: skip
    assert (
        "--penalty-beyond-teacher needs a --residual-to controller and an --intervention-penalty > 0" in capsys.readouterr().err
    )
    import gymnasium

    dummy = DummyVecEnv([lambda: gymnasium.make("Pendulum-v1")])
    with pytest.raises(TypeError, match="penalty_beyond_teacher needs a VecEnv with set_penalty_reference"):
        teacher_vec_env(dummy, "convoy", penalty_beyond_teacher=True)
    with pytest.raises(TypeError, match="penalty_beyond_teacher must be True or False, got 'no'"):
        teacher_vec_env(_penalized_env(50.0), "convoy", penalty_beyond_teacher="no")


def _dock_obs(gammas):
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import GapTask

    pipe = SwarmPipeline(SwarmConfig.paper_case(1), GapTask(observe_situation=True), batch_size=len(gammas),
                         gamma=np.array(gammas), max_episode_steps=50)  # fmt: skip
    return pipe.reset(seed=5)[0]


def test_a_scale_per_mode_bounds_each_robot_by_the_mode_its_controller_is_in():
    from swarm_env.policies import DockPolicy
    from swarm_env.policies.residual import Correction, PlusTeacher

    obs = _dock_obs([1.0, 5.0])  # dock docks at gamma 1 and is the convoy at gamma 5
    dock = DockPolicy()
    np.testing.assert_array_equal(dock.mode(obs), [[0] * 20, [1] * 20])
    per_mode = Correction("dock", {"dock": 0.1, "convoy": 0.3})
    added = per_mode(obs, np.full((*obs.shape[:-1], 2), 4.0)) - dock(obs)  # clipped to 1, then scaled per mode
    np.testing.assert_allclose(added[0], 0.1, atol=1e-12)
    np.testing.assert_allclose(added[1], 0.3, atol=1e-12)
    plus = PlusTeacher(lambda o: np.full((*o.shape[:-1], 2), -0.5), "dock", {"convoy": 0.3, "dock": 0.1})
    want = np.where(dock.mode(obs) == 0, -0.05, -0.15)[..., None].repeat(2, axis=-1)
    np.testing.assert_allclose(plus(obs) - dock(obs), want, atol=1e-12)
    one = Correction("dock", 0.2)  # one number: every mode alike
    np.testing.assert_allclose(one(obs, np.ones((*obs.shape[:-1], 2))) - dock(obs), 0.2, atol=1e-12)


def test_training_adds_the_scale_of_each_robots_mode():
    from swarm_env.control import GammaRange
    from swarm_env.policies import DockPolicy
    from swarm_env.policies.residual import teacher_vec_env
    from swarm_env.tasks import GapTask

    env = RobotSlotVecEnv(2, SwarmConfig.paper_case(1), task=GapTask(observe_situation=True), gamma=GammaRange(0.5, 20.0),
                          residual=False, max_episode_steps=20)  # fmt: skip
    env.seed(3)
    sent = []
    inner_step = env.step_async
    env.step_async = lambda actions: (sent.append(np.array(actions)), inner_step(actions))[1]
    venv = teacher_vec_env(env, "dock", {"dock": 0.1, "convoy": 0.3})
    modes = set()
    for _ in range(3):
        obs = venv.reset()
        mode = DockPolicy().mode(obs)
        modes |= set(mode.tolist())
        venv.step(np.ones((env.num_envs, 2)))
        want = np.where(mode == 0, 0.1, 0.3)[:, None].repeat(2, axis=-1)
        np.testing.assert_allclose(sent[-1] - DockPolicy()(obs), want, atol=1e-12)
    assert modes == {0, 1}  # the seeds drew gammas in and out of dock's range: both scales were applied


@pytest.mark.parametrize(
    ("scale", "residual_to", "message"),
    [
        ({"dock": 0.1}, "dock", r"needs one scale for each of its modes \['dock', 'convoy'\]"),
        ({"dock": 0.1, "convoy": 0.3, "field": 1.0}, "dock", "needs one scale for each of its modes"),
        ({"dock": 0.1, "convoy": 0.0}, "dock", "correction_scale must be a number > 0"),
        ({"dock": 0.1, "convoy": 0.3}, "convoy", r"needs one scale for each of its modes \['convoy'\]"),
        ({"convoy": 0.3}, None, "correction_scale per mode needs a residual_to controller"),
    ],
)
def test_a_bad_scale_per_mode_is_named(scale, residual_to, message):
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match=message):
        TrainConfig(residual_to=residual_to, correction_scale=scale).validate()


def test_the_train_cli_takes_a_scale_per_mode(capsys, tmp_path):
    import argparse

    from swarm_env import cli
    from swarm_env.cli.train import _correction_scale, add_train

    parser = argparse.ArgumentParser()
    add_train(parser.add_subparsers())
    words = parser.parse_args(["train", "--correction-scale", "dock=0.1", "convoy=0.3", "--seed", "2"]).correction_scale
    assert _correction_scale(words) == {"dock": 0.1, "convoy": 0.3}  # the words stop at the next flag
    assert _correction_scale(parser.parse_args(["train", "--correction-scale", "0.2"]).correction_scale) == 0.2
    for bad in (["0.1", "convoy=0.3"], ["dock=0.1", "dock=0.2"], ["0.1", "0.2"], ["dock=x"], ["=0.1"], ["x"]):
        with pytest.raises(SystemExit):
            cli.main(["train", "--correction-scale", *bad, "--timesteps", "64", "--num-swarms", "1", "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert (
            f"--correction-scale takes one number or one MODE=NUMBER per mode (e.g. dock=0.1 convoy=0.3), got {' '.join(bad)!r}"
            in err
        )
    with pytest.raises(SystemExit):
        cli.main(["train", "--correction-scale", "dock=0.1", "--timesteps", "64", "--num-swarms", "1", "--out", str(tmp_path)])
    assert (
        "--correction-scale per mode of 'dock' needs one scale for each of its modes ['dock', 'convoy']"
        in capsys.readouterr().err
    )
    assert not list(tmp_path.iterdir())  # nothing trained


def test_a_scale_per_mode_of_a_one_mode_controller_is_its_one_scale():
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.policies.residual import Correction
    from swarm_env.training import TrainConfig

    TrainConfig(residual_to="convoy", correction_scale={"convoy": 0.3}).validate()
    obs, _ = SwarmPipeline(batch_size=2, task="gap", gamma=5.0).reset(seed=1)
    np.testing.assert_allclose(Correction("convoy", {"convoy": 0.3})(obs, -np.ones((*obs.shape[:-1], 2))) - ConvoyPolicy()(obs),
                               -0.3, atol=1e-12)  # fmt: skip
    with pytest.raises(ValueError, match="correction_scale must be a number > 0"):  # a scale, not a dict, per mode
        Correction("dock", {"dock": {"dock": 0.1, "convoy": 0.3}, "convoy": 0.3})


def test_a_run_trained_with_a_scale_per_mode_keeps_it(tmp_path):
    from swarm_env.policies import DockPolicy, load_policy
    from swarm_env.training import TrainConfig, train

    scale = {"dock": 0.1, "convoy": 0.3}
    cfg = TrainConfig(timesteps=640, num_swarms=1, n_steps=32, batch_size=320, eval_every=0, out=str(tmp_path / "run"),
                      progress=False, warm_start=None, correction_scale=scale)  # fmt: skip
    run = train(cfg)
    assert json.loads((run / "config.json").read_text())["train"]["correction_scale"] == scale
    policy = load_policy(run)
    obs = _dock_obs([1.0, 5.0])
    net = np.clip(policy._correction(obs), -1.0, 1.0)
    bound = np.array([0.1, 0.3])[:, None, None]  # swarm 0 at gamma 1 (docking), swarm 1 at gamma 5 (the convoy)
    np.testing.assert_allclose(policy(obs), DockPolicy()(obs) + bound * net, atol=1e-12)
