"""RL behind the filter: the robot-slot VecEnv honours SB3's contract and trains."""

import json
import sys

import gymnasium
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")


from swarm_env import SwarmConfig
from swarm_env.base_model import base_forces
from swarm_env.rl import RobotSlotVecEnv


def test_slots_are_robots_and_truncation_follows_the_sb3_contract():
    env = RobotSlotVecEnv(num_swarms=3, gamma=5.0, max_episode_steps=5)
    assert env.num_envs == 60
    env.seed(1)
    obs = env.reset()
    assert obs.shape == (60, 47)
    assert obs.dtype == np.float32
    for t in range(1, 6):
        obs, rew, dones, infos = env.step(env.reference_actions())
        assert rew.shape == (60,)
        assert dones.shape == (60,)
        assert dones.all() == (t == 5)
        assert dones.any() == (t == 5)
    assert all(i["TimeLimit.truncated"] for i in infos)
    assert infos[7]["terminal_observation"].shape == (47,)
    assert not np.array_equal(infos[7]["terminal_observation"], obs[7])  # obs is the new episode's
    assert np.all(env.core.steps == 0)
    for k in range(60):
        assert env.observation_space.contains(obs[k])


def test_seeded_reset_is_reproducible_and_actions_are_validated():
    a, b = RobotSlotVecEnv(num_swarms=2, gamma=None), RobotSlotVecEnv(num_swarms=2, gamma=None)
    a.seed(4)
    b.seed(4)
    assert np.array_equal(a.reset(), b.reset())
    acts = np.random.default_rng(0).uniform(-1, 1, (40, 2)).astype(np.float32)
    for _ in range(20):
        oa, ra, _, _ = a.step(acts)
        ob, rb, _, _ = b.step(acts)
    assert np.array_equal(oa, ob)
    assert np.array_equal(ra, rb)
    with pytest.raises(ValueError, match="shape"):
        a.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="finite"):
        a.step(np.full((40, 2), np.nan))
    with pytest.raises(TypeError, match="n_robots"):
        RobotSlotVecEnv(n_robot=3)


def test_the_filter_makes_a_random_policy_safe_per_slot():
    env = RobotSlotVecEnv(num_swarms=4, gamma=5.0, max_episode_steps=1000)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    worst = np.inf
    for _ in range(150):
        _, _, _, infos = env.step(rng.uniform(-1, 1, (env.num_envs, 2)))
        worst = min(worst, min(i["min_distance"] for i in infos))
    assert worst >= SwarmConfig().r_s - 1e-3


def test_penalty_and_reference_actions():
    env = RobotSlotVecEnv(num_swarms=1, gamma=5.0, intervention_penalty=1.0)
    env.seed(0)
    env.reset()
    ref = env.reference_actions()
    assert np.array_equal(ref * 32.0, base_forces(env.core).raw.reshape(-1, 2))  # eq. (14) in action units
    _, r_pen, _, _ = env.step(np.full((20, 2), 6.25))  # the full 200 N box: the filter intervenes
    env2 = RobotSlotVecEnv(num_swarms=1, gamma=5.0)
    env2.seed(0)
    env2.reset()
    _, r, _, _ = env2.step(np.full((20, 2), 6.25))
    assert np.all(r_pen <= r + 1e-6)
    assert np.any(r_pen < r - 1e-3)


def test_ppo_trains_one_shared_policy_behind_the_filter_and_the_sweep_evaluates_it(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from swarm_env.evaluation import frequency_sweep

    env = VecMonitor(RobotSlotVecEnv(num_swarms=2, gamma=5.0, max_episode_steps=32))
    model = PPO(
        "MlpPolicy", env, n_steps=32, batch_size=320, n_epochs=1, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]}
    )
    model.learn(total_timesteps=2 * 40 * 32)
    model.save(tmp_path / "shared")
    res = frequency_sweep(
        {"ppo+cbf": {"policy": str(tmp_path / "shared.zip"), "gamma": 5.0}}, omegas=[3.0], trials=1, progress=False, min_time=3.0
    )
    assert np.isfinite(res["ppo+cbf"].rho_Tf[0])
    assert res["ppo+cbf"].min_distance[0] >= 0.8 - 1e-3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"num_swarms": 0}, "num_swarms"),
        ({"num_swarms": 2.5}, "num_swarms"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"intervention_penalty": -1.0}, "intervention_penalty"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RobotSlotVecEnv(**kwargs)


def test_infos_after_an_auto_reset_describe_the_new_episode():
    """After a truncation the returned obs is the new episode's; so are reference_action and min_distance
    (they described the terminal state before, which broke imitation targets)."""
    env = RobotSlotVecEnv(num_swarms=2, gamma=5.0, max_episode_steps=5)
    env.seed(0)
    env.reset()
    actions = np.random.default_rng(1).uniform(-1, 1, (40, 2))
    for _ in range(4):
        _, _, dones, infos = env.step(actions)
        assert not dones.any()
    obs, _, dones, infos = env.step(actions)
    assert dones.all()
    ref = env.reference_actions()
    md = env.core.min_distance()
    assert np.array_equal(env.core.steps, [0, 0])
    for k, info in enumerate(infos):
        assert np.array_equal(info["reference_action"], ref[k])
        assert info["min_distance"] == md[k // 20]
        assert info["time"] == 0.0
        assert info["TimeLimit.truncated"] is True
        assert not np.array_equal(info["terminal_observation"], obs[k])
    assert np.array_equal(obs[:, :2], np.zeros((40, 2)))  # the new episode starts at rest


# ----------------------------------------------------------------------------- swarm-env train / evaluate
def test_train_writes_a_run_folder_that_evaluate_and_the_sweep_load_as_trained(tmp_path):
    import json

    import pandas as pd

    from swarm_env.evaluation import frequency_sweep
    from swarm_env.evaluation.episodes import EVALUATION_COLUMNS, evaluate
    from swarm_env.training import RunPolicy, TrainConfig, train

    out = train(
        TrainConfig(timesteps=4000, num_swarms=1, max_episode_steps=50, residual=True, out=str(tmp_path / "run"), progress=False)
    )
    assert {p.name for p in out.iterdir()} >= {"model.zip", "config.json", "progress.csv", "normalization.npz"}
    prog = pd.read_csv(out / "progress.csv")
    assert len(prog) >= 2  # episodes are reported early
    assert list(prog.columns[:9]) == ["timesteps", "episode", "return", "length", "success", "collisions", "interventions",
                                     "min_distance", "fragmented"]  # fmt: skip
    assert (prog["collisions"] == 0).all()  # behind the sampled filter
    info = json.loads((out / "config.json").read_text())
    assert info["residual"] is True
    assert info["task"]["name"] == "gap"
    policy = RunPolicy(out)
    assert policy.residual
    assert type(policy.task()).__name__ == "GapTask"
    df = evaluate({"ppo": str(out), "base": "base", "random": "random"}, gammas=[None, 5.0], episodes=2, max_episode_steps=30)
    assert list(df.columns) == EVALUATION_COLUMNS
    assert len(df) == 3 * 2 * 2
    assert set(df["condition"]) == {"none", "sampled"}  # the run's own condition; "none" without the filter
    with pytest.warns(UserWarning, match="trained on the 'gap' task and is swept under the periodic field"):
        res = frequency_sweep({"ppo": {"policy": str(out), "gamma": 5.0}}, omegas=[3.0], trials=1, progress=False, min_time=3.0)
    assert res.config["controllers"][0]["residual"] is True  # run as it was trained
    with pytest.raises(ValueError, match="already holds a trained model"):
        train(TrainConfig(timesteps=100, num_swarms=1, out=str(out), progress=False))


def test_a_zip_that_is_not_a_model_and_a_bad_train_config_are_clear_errors(tmp_path):
    from swarm_env.evaluation import SB3Policy
    from swarm_env.training import TrainConfig, load_policy

    bad = tmp_path / "x.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="is not a saved stable-baselines3"):
        SB3Policy(str(bad))
    with pytest.raises(FileNotFoundError, match="not a training run folder"):
        load_policy(tmp_path)
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(algo="dqn").validate()
    with pytest.raises(ValueError, match="task"):
        TrainConfig(task="maze").validate()


def test_the_cleanrl_style_example_runs():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "examples" / "train_ppo.py"
    spec = importlib.util.spec_from_file_location("train_ppo", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["train_ppo"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    import tempfile

    out = Path(tempfile.mkdtemp()) / "run"
    res = mod.main(
        ["--timesteps", "3000", "--num-swarms", "1", "--episode-steps", "40", "--eval-episodes", "1", "--out", str(out)]
    )
    assert res["collisions"] == 0
    assert (out / "model.zip").exists()


def test_sb3_trains_on_the_batched_swarmcbf_env_through_swarm_slots():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env

    from swarm_env.rl import SwarmSlotVecEnv

    env = SwarmSlotVecEnv(num_swarms=2, max_episode_steps=20, n_robots=6, layout="hexagonal")
    env.seed(0)
    obs = env.reset()
    assert obs.shape == (2, 6 * 47)
    assert np.array_equal(env.reset_infos[0]["reference_action"], env.reference_actions()[0])
    for _ in range(20):
        obs, rewards, dones, infos = env.step(env.reference_actions())
    assert dones.all()
    assert rewards.shape == (2,)
    assert "swarm_episode" in infos[0]
    assert "terminal_observation" in infos[0]
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
    model.learn(64)
    check_env(gymnasium.make("SwarmCBF-v0", n_robots=6, layout="hexagonal"), warn=False)


def test_sac_runs_load_from_the_bare_zip_and_mixed_tasks_need_an_explicit_task(tmp_path):
    from swarm_env.evaluation import SB3Policy
    from swarm_env.evaluation.episodes import evaluate
    from swarm_env.training import TrainConfig, train

    sac = train(
        TrainConfig(algo="sac", timesteps=600, num_swarms=1, max_episode_steps=20, out=str(tmp_path / "sac"), progress=False)
    )
    assert SB3Policy(str(sac / "model.zip")).model.__class__.__name__ == "SAC"
    ppo = train(
        TrainConfig(task="periodic", timesteps=800, num_swarms=1, max_episode_steps=20, out=str(tmp_path / "p"), progress=False)
    )
    with pytest.raises(ValueError, match="different tasks"):
        evaluate({"sac": str(sac), "ppo": str(ppo)}, episodes=1, max_episode_steps=5)
    with pytest.warns(UserWarning, match="trained on the 'periodic' task and is evaluated on 'gap'"):
        df = evaluate({"sac": str(sac), "ppo": str(ppo)}, task="gap", episodes=1, max_episode_steps=5)
    assert len(df) == 2


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"episodes": 0}, ValueError, "episodes"),
        ({"condition": "exact"}, ValueError, "condition"),
        ({"controllers": {}}, ValueError, "controllers must not be empty"),
        ({"controllers": {"x": "/nonexistent.zip"}}, FileNotFoundError, "no saved model"),
        ({"task": "maze"}, ValueError, "task must be one of"),
    ],
)
def test_evaluate_rejects_bad_input(kwargs, error, match):
    from swarm_env.evaluation.episodes import evaluate

    args = {"controllers": {"base": "base"}, "episodes": 1, "max_episode_steps": 2, **kwargs}
    with pytest.raises(error, match=match):
        evaluate(**args)


def test_train_seeds_gamma_range_and_periodic_evaluation_feed_the_protocol(tmp_path, capsys):
    import pandas as pd

    from swarm_env import cli
    from swarm_env.evaluation.episodes import evaluate

    out = tmp_path / "runs"
    argv = ["train", "--task", "gap", "--timesteps", "2000", "--num-swarms", "1", "--max-episode-steps", "20",
            "--seeds", "0", "1", "--gamma", "0.5:20", "--eval-every", "1000", "--eval-episodes", "1",
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 0
    assert sorted(p.name for p in out.iterdir()) == ["seed0", "seed1"]
    ev = pd.read_csv(out / "seed0" / "eval.csv")
    assert sorted(ev["gamma"].unique()) == [0.5, 1.0, 5.0, 20.0]
    assert ev["timesteps"].nunique() >= 2  # at the interval and at the end
    # best/: the policy of the evaluation with the highest mean success, as a run folder that replays it
    best = json.loads((out / "seed0" / "best" / "config.json").read_text())
    means = ev.groupby("timesteps", sort=True)["success"].mean()
    assert best["timesteps"] == means.idxmax()  # the first of equals
    assert best["selected_by"]["mean_success"] == pytest.approx(means.max())
    from swarm_env.training import EVAL_SEED

    again = evaluate({"ppo": str(out / "seed0" / "best")}, gammas=[0.5, 1.0, 5.0, 20.0], episodes=1, seed=EVAL_SEED,
                     max_episode_steps=20)  # fmt: skip
    then = ev[ev["timesteps"] == best["timesteps"]]
    np.testing.assert_allclose(again["return"].to_numpy(), then["return"].to_numpy(), rtol=1e-5)
    prog = pd.read_csv(out / "seed0" / "progress.csv")
    assert prog["gamma"].between(0.5, 20).all()
    assert prog["gamma"].nunique() > 1  # one draw per swarm episode
    df = evaluate({"ppo": str(out), "base": "base", "field": "field"}, gammas=[5.0], episodes=2, max_episode_steps=10)
    assert sorted(df.loc[df["controller"] == "ppo", "run"].unique()) == ["seed0", "seed1"]
    assert set(df.loc[df["controller"] != "ppo", "run"]) == {"-"}
    assert cli.main(argv) == 0  # every seed already trained: nothing is redone
    assert cli.main(["evaluate", "--policy", f"ppo={out}", "base", "field+base", "--gammas", "1", "5", "--episodes", "2",
                     "--max-episode-steps", "10", "--out", str(tmp_path / "ev"), "--no-progress"]) == 0  # fmt: skip
    names = {p.name for p in (tmp_path / "ev").iterdir()}
    assert names >= {"evaluation.csv", "summary.csv", "summary.md", "success_vs_gamma.png", "learning_curves.png"}
    summary = pd.read_csv(tmp_path / "ev" / "summary.csv")
    assert set(summary.loc[summary["controller"] == "ppo", "n_runs"]) == {2}
    assert cli.main(["evaluate", "--policy", f"best={out}/seed*/best", "--gammas", "5", "--episodes", "1",
                     "--max-episode-steps", "10", "--out", str(tmp_path / "ev2"), "--no-progress"]) == 0  # fmt: skip
    assert sorted(pd.read_csv(tmp_path / "ev2" / "evaluation.csv")["run"].unique()) == ["seed0/best", "seed1/best"]
    assert set(pd.read_csv(tmp_path / "ev2" / "summary.csv")["n_runs"]) == {2}
    with pytest.raises(SystemExit):
        cli.main(["evaluate", "--policy", f"x={out}/nothing*", "--out", str(tmp_path / "ev3")])
    assert "matches no run folder" in capsys.readouterr().err
    with pytest.raises(ValueError, match="the same run folder is given twice"):
        evaluate({"ppo": [str(out / "seed0"), str(out / "seed0")]}, gammas=[5.0], episodes=1, max_episode_steps=5)
    # the gap policy (control entries in its observation) also runs under the periodic field
    with pytest.warns(UserWarning, match="trained on the .gap. task"):
        per = evaluate({"ppo": str(out / "seed0")}, task="periodic", gammas=[5.0], episodes=1, max_episode_steps=5)
    assert len(per) == 1


def test_train_rejects_a_bad_gamma_range_and_penalty():
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match=r"LOW:HIGH|GammaRange"):
        TrainConfig(gamma="20:0.5").validate()
    with pytest.raises(ValueError, match="intervention_penalty must be a number >= 0"):
        TrainConfig(intervention_penalty=-1.0).validate()
    with pytest.raises(ValueError, match="gamma"):
        TrainConfig(gamma="fast").validate()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"discount": 1.0}, "discount must be in"),
        ({"reward": {"nope": 1.0}}, "unknown weights"),
        ({"reward": {"team": 2.0}}, "team must be in"),
        ({"log_std_init": float("inf")}, "log_std_init"),
        ({"eval_every": -1}, "eval_every"),
        ({"eval_episodes": 0}, "eval_episodes"),
        ({"target_kl": 0.0}, "target_kl must be"),
    ],
)
def test_train_config_names_the_bad_field(kwargs, match):
    from swarm_env.training import TrainConfig

    with pytest.raises(ValueError, match=match):
        TrainConfig(**kwargs).validate()


def test_evaluate_refuses_a_folder_without_runs(tmp_path):
    from swarm_env.evaluation.episodes import evaluate

    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no run folder"):
        evaluate({"ppo": str(tmp_path / "empty")}, episodes=1, max_episode_steps=2)


def test_a_list_of_seed_folders_gives_every_run_one_label(tmp_path):
    from swarm_env.evaluation.episodes import expand_runs

    def finished(folder):
        folder.mkdir(parents=True)
        (folder / "model.zip").write_bytes(b"")
        (folder / "config.json").write_text("{}")

    for group in ("gap-ppo", "gap-ppo-cold"):  # what a glob such as runs/gap-ppo* matches: two folders of seeds
        for seed in ("seed0", "seed1"):
            finished(tmp_path / group / seed)
    finished(tmp_path / "one")
    groups = [str(tmp_path / "gap-ppo"), str(tmp_path / "gap-ppo-cold")]
    entries = expand_runs({"ppo": groups, "single": [str(tmp_path / "one")]})
    assert [run for name, run, _ in entries if name == "ppo"] == [
        "gap-ppo/seed0", "gap-ppo/seed1", "gap-ppo-cold/seed0", "gap-ppo-cold/seed1"
    ]  # fmt: skip
    assert [(run, spec) for name, run, spec in entries if name == "single"] == [("one", str(tmp_path / "one"))]
    with pytest.raises(ValueError, match="the same run folder is given twice"):
        expand_runs({"ppo": [str(tmp_path / "gap-ppo"), str(tmp_path / "gap-ppo" / "seed0")]})
    with pytest.raises(ValueError, match="the same run folder is given twice"):
        expand_runs({"ppo": [str(tmp_path / "one"), str(tmp_path / "one")]})
    finished(tmp_path / "one" / "x" / "one")  # a run below a run of the same name: both keep a name
    nested = expand_runs({"p": [str(tmp_path / "one"), str(tmp_path / "one" / "x" / "one")]})
    assert [run for _, run, _ in nested] == ["one", "one/x/one"]


def test_unfinished_runs_are_named_not_evaluated_as_their_checkpoints(tmp_path):
    from swarm_env.evaluation.episodes import expand_runs
    from swarm_env.training import TrainConfig, train_seeds

    run = tmp_path / "group" / "seed3"  # killed mid-training: its best/ so far, no model.zip at the top
    (run / "best").mkdir(parents=True)
    (run / "best" / "model.zip").write_bytes(b"")
    (run / "best" / "config.json").write_text("{}")
    (run / "progress.csv").write_text("episode\n")
    with pytest.raises(FileNotFoundError, match="has not finished"):
        expand_runs({"ppo": str(run)})
    done = tmp_path / "group" / "seed0"
    done.mkdir()
    (done / "model.zip").write_bytes(b"")
    (done / "config.json").write_text("{}")
    with pytest.raises(FileNotFoundError, match=r"\['seed3'\] have not finished training"):
        expand_runs({"ppo": str(tmp_path / "group")})
    (run / "model.zip").write_bytes(b"")  # the final save cut off before config.json
    with pytest.raises(FileNotFoundError, match=r"\['seed3'\] have not finished training"):
        expand_runs({"ppo": str(tmp_path / "group")})
    with pytest.raises(ValueError, match=r"seed3 holds a model\.zip but no config\.json"):
        train_seeds(TrainConfig(out=str(tmp_path / "group"), timesteps=64, num_swarms=1), [0, 3])  # seed0 kept, 3 refused


def test_train_seeds_keeps_a_finished_seed_of_the_same_settings_and_refuses_one_of_others(tmp_path, monkeypatch):
    import dataclasses
    from pathlib import Path

    from swarm_env import training
    from swarm_env.policies.residual import teacher_record
    from swarm_env.training import TrainConfig, train_seeds

    cfg = TrainConfig(out=str(tmp_path / "group"), timesteps=64, num_swarms=1)
    trained = []
    monkeypatch.setattr(training, "train", lambda c: trained.append(c.seed) or Path(c.out))

    def finished(seed: int, **changes) -> None:
        folder = tmp_path / "group" / f"seed{seed}"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "model.zip").write_bytes(b"")
        run = dataclasses.replace(cfg, seed=seed, out=str(folder), progress=False, **changes).resolved()
        info = {"train": dataclasses.asdict(run), "teacher": teacher_record("dock")}
        (folder / "config.json").write_text(json.dumps(info))

    finished(0)  # this training's, shown without its progress bar: kept
    assert train_seeds(cfg, [0, 1]) == [tmp_path / "group" / "seed0", tmp_path / "group" / "seed1"]
    assert trained == [1]
    finished(2, log_std_init=-1.0)  # another training's noise
    with pytest.raises(ValueError, match=r"seed2 holds a finished run trained with other settings \(log_std_init: -1.0 there"):
        train_seeds(cfg, [3, 2])
    assert trained == [1]  # refused before seed 3 trained
    (tmp_path / "group" / "model.zip").write_bytes(b"")  # a single run's folder: not a folder of seeds
    with pytest.raises(ValueError, match=r"group holds a single run \(model\.zip\): train the seeds into another out folder"):
        train_seeds(cfg, [3])
    assert trained == [1]


def test_the_train_cli_says_which_seeds_it_kept(tmp_path, capsys):
    from swarm_env import cli

    args = ["train", "--task", "gap", "--timesteps", "64", "--num-swarms", "1", "--n-steps", "32", "--batch-size", "32",
            "--eval-every", "0", "--warm-start", "none", "--no-progress", "--out", str(tmp_path / "s")]  # fmt: skip
    assert cli.main([*args, "--seeds", "0"]) == 0
    first = capsys.readouterr().out
    assert first.startswith("trained ppo on gap")
    assert "no swarm episode ended within the budget ->" in first  # 64 robot-steps: not one 1000-step episode
    assert cli.main([*args, "--seeds", "0", "1"]) == 0
    out = capsys.readouterr().out
    assert "kept the finished run (same settings) of ppo on gap for 64 robot-steps" in out
    assert f"-> {tmp_path / 's' / 'seed0'}" in out.split("\n")[0]  # seed 0 kept, seed 1 trained
    assert "trained ppo on gap for 64 robot-steps" in out
    with pytest.raises(SystemExit):
        cli.main([*args, "--seeds", "2", "--log-std-init", "nan"])
    assert "--log-std-init must be a finite number, got nan" in capsys.readouterr().err


def test_a_registered_task_without_reward_weights_trains_on_its_own_reward():
    from swarm_env.tasks import TASKS, GapTask, register_task
    from swarm_env.training import TrainConfig, _make_env

    class NarrowGap(GapTask):  # a user's task: its class takes no reward=
        def __init__(self) -> None:
            super().__init__(gap=1.8)

    register_task("narrow-gap", NarrowGap)
    try:
        cfg = TrainConfig(task="narrow-gap", num_swarms=1)
        cfg.validate()  # the default reward (the torn weight) does not apply to it
        env, task, _ = _make_env(cfg)
        assert isinstance(task, NarrowGap)
        assert task.reward_weights.torn == 0.0
        from types import SimpleNamespace

        from swarm_env.training import RECIPES, _run_info

        model = SimpleNamespace(num_timesteps=1)
        assert _run_info(cfg, env, task, 1000, model, 1.0, 0)["train"]["reward"] is None  # its own reward, recorded so
        recorded = _run_info(TrainConfig(num_swarms=1), env, task, 1000, model, 1.0, 0)["train"]["reward"]
        assert recorded == RECIPES["dock"]["reward"]  # the gap task's default, for the controller it corrects
        env.close()
        with pytest.raises(ValueError, match="reward is set but task 'narrow-gap' takes no reward weights"):
            TrainConfig(task="narrow-gap", reward={"torn": 5.0}).validate()
    finally:
        TASKS.pop("narrow-gap")


def test_evaluate_takes_an_existing_path_with_brackets_as_a_path(tmp_path, monkeypatch):
    from swarm_env.cli.train import _parse_policies

    (tmp_path / "exp[1]").mkdir()
    (tmp_path / "exp1").mkdir()
    monkeypatch.chdir(tmp_path)
    assert _parse_policies(["a=exp[1]"]) == {"a": "exp[1]"}
    assert _parse_policies(["a=exp?"]) == {"a": ["exp1"]}


def test_an_interrupted_evaluation_resumes_with_the_controllers_it_had_not_finished(tmp_path, monkeypatch, capsys):
    import pandas as pd

    from swarm_env import cli
    from swarm_env.evaluation import episodes

    argv = ["evaluate", "--policy", "base", "field", "convoy", "--gammas", "1", "5", "--episodes", "2",
            "--max-episode-steps", "8", "--no-progress"]  # fmt: skip
    assert cli.main([*argv, "--out", str(tmp_path / "whole")]) == 0
    whole = pd.read_csv(tmp_path / "whole" / "evaluation.csv")
    assert sorted(p.name for p in (tmp_path / "whole").iterdir() if "partial" in p.name) == []  # removed at the end

    real, ran, stop = episodes._run_episodes, [], [True]

    def stopping(c, *a, **k):
        if c.name == "convoy" and stop[0]:
            raise KeyboardInterrupt
        ran.append(c.name)
        return real(c, *a, **k)

    monkeypatch.setattr(episodes, "_run_episodes", stopping)
    out = tmp_path / "cut"
    assert cli.main([*argv, "--out", str(out)]) == 130  # base and field saved, convoy interrupted
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert sorted(pd.read_csv(out / "evaluation.partial.csv")["controller"].unique()) == ["base", "field"]
    assert ran == ["base", "field"]
    ran.clear()
    stop[0] = False  # let convoy through this time
    assert cli.main([*argv, "--out", str(out)]) == 0
    assert ran == ["convoy"]  # only the controller it had not finished
    pd.testing.assert_frame_equal(pd.read_csv(out / "evaluation.csv"), whole)
    (out / "evaluation.partial.json").write_text("{}")  # a partial evaluation of another command
    with pytest.raises(SystemExit):
        cli.main([*argv, "--episodes", "3", "--out", str(out)])
    assert "partial evaluation of another command" in capsys.readouterr().err


def test_evaluate_refuses_resume_hooks_of_the_wrong_kind():
    import pandas as pd

    from swarm_env.evaluation.episodes import evaluate

    with pytest.raises(TypeError, match="done must be a DataFrame"):
        evaluate({"base": "base"}, episodes=1, max_episode_steps=2, done=[{"controller": "base"}])
    with pytest.raises(ValueError, match="done lacks the evaluation columns"):
        evaluate({"base": "base"}, episodes=1, max_episode_steps=2, done=pd.DataFrame({"controller": ["base"]}))
    with pytest.raises(TypeError, match="on_result must be a callable"):
        evaluate({"base": "base"}, episodes=1, max_episode_steps=2, on_result="out.csv")
