"""Train a policy behind the CBF filter with stable-baselines3, and load it back (``swarm-env train``).

One policy is shared by every robot (:class:`swarm_env.rl.RobotSlotVecEnv`: a slot per robot of a
batch of swarms, one batched pipeline). A run folder holds everything needed to use the policy as
it was trained:

* ``model.zip`` (the SB3 model), ``normalization.npz`` (VecNormalize's observation statistics, if
  used), ``config.json`` (the :class:`TrainConfig`, the task spec, the swarm configuration, action
  scale, residual mode, package versions, wall time, throughput);
* ``progress.csv``: one row per finished swarm episode (timesteps, return, success, collisions,
  intervention rate, min distance, fragmented, the episode's gamma, wall time), written as training goes;
* ``eval.csv``: the deterministic evaluation at fixed intervals (``eval_every`` robot-steps): the
  current policy at each of ``eval_gammas`` on ``eval_episodes`` fixed start states, one row per
  (timesteps, gamma, episode), columns as ``evaluation.csv`` plus ``timesteps``;
* ``best/`` (when evaluations run: ``eval_every`` > 0): a run folder (model.zip, normalization.npz if
  used, config.json) of the policy at the evaluation whose mean success over ``eval_gammas`` was the
  highest (the first of equals; its config.json says when: ``timesteps``, ``selected_by``), as SB3's
  EvalCallback keeps a best model. The evaluation's
  start states (seed ``EVAL_SEED``) are not docs/rl.md's, so the best checkpoint is chosen on other
  episodes than those it is reported on;
* ``tb/`` TensorBoard logs when TensorBoard is installed.

:func:`swarm_env.policies.load_policy` turns a run folder into a controller for the sweep and the evaluation.
Needs the ``rl`` extra: ``pip install -c constraints.txt "swarm-env[rl]"``.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any, cast

import numpy as np

from swarm_env.policies.residual import teacher_record
from swarm_env.policies.sb3 import LivePolicy, RunPolicy, load_policy, run_state, task_from_spec
from swarm_env.tasks import TASK_EPISODE_STEPS
from swarm_env.train_callbacks import EVAL_SEED, PROGRESS_COLUMNS, evaluator, progress_logger
from swarm_env.train_config import EVAL_GAMMAS, RECIPES, TRAIN_REWARD, TrainConfig, _takes_reward, default_teacher, recipe

__all__ = [
    "EVAL_GAMMAS",
    "PROGRESS_COLUMNS",
    "RECIPES",
    "TASK_EPISODE_STEPS",
    "TRAIN_REWARD",
    "LivePolicy",
    "RunPolicy",
    "TrainConfig",
    "default_teacher",
    "load_policy",
    "recipe",
    "task_from_spec",
    "train",
    "train_seeds",
]


def _make_env(cfg: TrainConfig) -> Any:
    cfg = cfg.resolved()
    from swarm_env.config import SwarmConfig
    from swarm_env.rl import RobotSlotVecEnv
    from swarm_env.tasks import make_task

    swarm = SwarmConfig.paper_case(cfg.case)
    task = make_task(cfg.task, swarm)
    if cfg.reward and _takes_reward(cfg.task):
        from swarm_env.tasks import TASKS, RewardWeights

        cls: Any = TASKS[cfg.task]  # the built-in tasks take reward=
        task = cls(reward=RewardWeights(**cast(dict, cfg.reward)))
    if cfg.observe_situation:
        task.observe_situation = True
    steps = cfg.max_episode_steps or TASK_EPISODE_STEPS.get(cfg.task, 500)
    env = RobotSlotVecEnv(
        cfg.num_swarms,
        swarm,
        task=task,
        gamma=cfg.control_gamma(),
        condition=cfg.condition,
        residual=cfg.residual,
        intervention_penalty=cfg.intervention_penalty if cfg.gamma is not None else 0.0,
        max_episode_steps=steps,
    )
    return env, task, steps


def _sb3() -> Any:
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:  # pragma: no cover - optional extra
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled('training needs the rl extra: pip install -c constraints.txt "swarm-env[rl]"') from exc
    return stable_baselines3, torch


def _make_model(cfg: TrainConfig, venv: Any, num_envs: int, out: Path) -> Any:
    """The SB3 learner of ``cfg.algo`` on ``venv`` (TensorBoard logs in ``out/tb`` if TensorBoard is installed)."""
    from stable_baselines3 import PPO, SAC

    tb = None
    try:
        import tensorboard  # noqa: F401

        tb = str(out / "tb")
    except ImportError:
        pass
    common: dict[str, Any] = {"seed": cfg.seed, "device": "cpu", "verbose": 0, "tensorboard_log": tb}
    common["learning_rate"] = cfg.learning_rate
    common["gamma"] = cfg.discount
    if cfg.algo == "ppo":
        rollout = cfg.n_steps * num_envs
        k = max(1, round(rollout / cfg.batch_size))
        while rollout % k:  # a minibatch size that divides the rollout (SB3 warns about a truncated last one)
            k += 1
        common["policy_kwargs"] = {"log_std_init": cfg.log_std_init}
        return PPO("MlpPolicy", venv, n_steps=cfg.n_steps, batch_size=rollout // k, n_epochs=cfg.n_epochs,
                   target_kl=cfg.target_kl, **common)  # fmt: skip
    starts = min(5_000, cfg.timesteps // 10)  # learning starts within the budget, however small
    common["policy_kwargs"] = {"log_std_init": cfg.log_std_init}
    return SAC("MlpPolicy", venv, batch_size=cfg.batch_size, buffer_size=200_000, learning_starts=starts, **common)


def _train_record(cfg: TrainConfig) -> dict[str, Any]:
    """config.json's "train" entry of a resolved config: its fields, and for a registered task without
    reward= (which trains on its own reward) reward None."""
    return {**dataclasses.asdict(cfg), **({} if _takes_reward(cfg.task) else {"reward": None})}


def _run_info(cfg: TrainConfig, env: Any, task: Any, steps: int, model: Any, wall: float, episodes: int) -> dict[str, Any]:
    """config.json: everything needed to rebuild the env and run the policy as trained."""
    import swarm_env

    cfg = cfg.resolved()

    _, torch = _sb3()
    return {
        "train": _train_record(cfg),
        "task": task.spec(),
        "max_episode_steps": steps,
        "residual": cfg.residual,
        "action_scale": env.pipeline.action_scale,
        "gamma": cfg.gamma if not isinstance(cfg.control_gamma(), float) else cfg.control_gamma(),
        "condition": cfg.condition,
        "swarm_config": env.config.describe(),
        "versions": {"swarm-env": swarm_env.__version__, "torch": torch.__version__, "numpy": np.__version__},
        "wall_time_s": wall,
        "robot_steps_per_s": model.num_timesteps / wall,
        "episodes": episodes,
        "teacher": None if cfg.residual_to is None else teacher_record(cfg.residual_to),
    }


def train(cfg: TrainConfig) -> Path:
    """Train, save the run folder (see the module docstring) and return its path."""
    cfg = cfg.resolved()
    cfg.validate()
    _, torch = _sb3()
    from stable_baselines3.common.vec_env import VecNormalize

    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a folder")
    if (out / "model.zip").exists():
        raise ValueError(f"--out {out} already holds a trained model: choose another folder")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    env, task, steps = _make_env(cfg)
    env.seed(cfg.seed)
    inner = env
    if cfg.residual_to is not None:  # below VecNormalize: the teacher reads raw observations
        from swarm_env.policies.residual import teacher_vec_env

        beyond = bool(cfg.penalty_beyond_teacher)  # resolved at construction
        inner = teacher_vec_env(env, cfg.residual_to, cfg.correction_scale, penalty_beyond_teacher=beyond)
    discount = cast(float, cfg.discount)
    venv = VecNormalize(inner, norm_obs=True, norm_reward=True, gamma=discount) if cfg.normalize else inner
    model = _make_model(cfg, venv, env.num_envs, out)
    t0 = time.perf_counter()
    warm: dict[str, Any] | None = None
    if (
        cfg.resolved_warm_start() is not None
    ):  # its teacher's steps are not counted in num_timesteps; its time is in the wall time
        from swarm_env.policies.cloning import clone_into

        n = cfg.warm_start_steps or max(1, min(steps, cfg.timesteps // env.num_envs // 4))
        cloned = clone_into(
            model, venv, str(cfg.resolved_warm_start()), n, discount=discount, seed=cfg.seed, progress=cfg.progress
        )
        warm = {**cloned.as_dict(), "robot_steps": n * env.num_envs, "seconds": round(time.perf_counter() - t0, 2)}
    logger = progress_logger(cfg, env, out / "progress.csv", t0)
    from stable_baselines3.common.callbacks import CallbackList

    def save(folder: Path, **extra: Any) -> None:
        folder.mkdir(exist_ok=True)
        model.save(folder / "model.zip")  # config.json last: a folder without it is not a run folder yet
        if cfg.normalize:
            rms: Any = venv.obs_rms  # one RunningMeanStd (Box observations)
            np.savez(folder / "normalization.npz", mean=rms.mean, var=rms.var, clip_obs=venv.clip_obs, epsilon=venv.epsilon)
        info = _run_info(cfg, env, task, steps, model, time.perf_counter() - t0, logger.episode)
        info.update(warm_start=warm, **extra)
        (folder / "config.json").write_text(json.dumps(info, indent=1, default=str))

    def save_best(score: float) -> None:  # a run folder of the policy as it was then (SB3's EvalCallback's best model)
        new = out / "best.saving"  # written whole, then swapped in: an interrupted save leaves no mixed checkpoint
        shutil.rmtree(new, ignore_errors=True)
        save(new, timesteps=model.num_timesteps, selected_by={"eval_seed": EVAL_SEED, "mean_success": score,
             "episodes": cfg.eval_episodes, "gammas": list(cfg.eval_gammas)})  # fmt: skip
        shutil.rmtree(out / "best", ignore_errors=True)
        new.rename(out / "best")

    (out / "eval.csv").unlink(missing_ok=True)
    shutil.rmtree(out / "best", ignore_errors=True)
    callbacks = CallbackList([logger, evaluator(cfg, venv, steps, out / "eval.csv", task, save_best)])
    model.learn(total_timesteps=cfg.timesteps, callback=callbacks, tb_log_name="run")
    save(out)
    return out


#: TrainConfig fields that do not change what a training learns (a resumed group may differ in them).
_RUN_ONLY = ("out", "progress", "torch_threads")


def _check_kept(folder: Path, cfg: TrainConfig) -> None:
    """Raise a ValueError if the finished run in ``folder`` was trained with other settings than ``cfg`` (the
    fields both record, and the controller corrected), so that a group of seeds is never two trainings."""
    info = json.loads((folder / "config.json").read_text())
    cfg = cfg.resolved()
    want = json.loads(json.dumps(_train_record(cfg)))
    had = info.get("train", {})
    diff = [f"{k}: {had[k]!r} there, {want[k]!r} here" for k in want if k in had and k not in _RUN_ONLY and had[k] != want[k]]
    if cfg.residual_to is not None and info.get("teacher") is not None:
        teacher = json.loads(json.dumps(teacher_record(cfg.residual_to)))
        if info["teacher"] != teacher:
            diff.append(f"the {cfg.residual_to} it corrects: {info['teacher'].get('params')} there, {teacher['params']} here")
    if diff:
        raise ValueError(
            f"{folder} holds a finished run trained with other settings ({'; '.join(diff[:3])}"
            f"{'; ...' if len(diff) > 3 else ''}): train into another out folder, or remove that seed's folder"
        )


def train_seeds(cfg: TrainConfig, seeds: list[int]) -> list[Path]:
    """Train one run per seed, in ``cfg.out/seed{N}`` (the protocol's several training seeds); a seed
    whose folder already holds a finished run of the same settings is kept (an interrupted call resumes with
    the next seed), one of other settings refused before anything trains."""
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct ints, got {seeds!r}")
    if (Path(cfg.out) / "model.zip").exists():
        raise ValueError(f"{cfg.out} holds a single run (model.zip): train the seeds into another out folder")
    for seed in seeds:  # before any training: a kept seed must be this training's
        folder = Path(cfg.out) / f"seed{seed}"
        if run_state(folder) == "finished":
            _check_kept(folder, dataclasses.replace(cfg, seed=int(seed), out=str(folder)))
    out = []
    for seed in seeds:
        folder = Path(cfg.out) / f"seed{seed}"
        if run_state(folder) == "finished":
            out.append(folder)
            continue
        if (folder / "model.zip").exists():
            raise ValueError(
                f"{folder} holds a model.zip but no config.json: its training stopped while saving; "
                "remove the folder to train that seed again"
            )
        train(dataclasses.replace(cfg, seed=int(seed), out=str(folder)))
        out.append(folder)
    return out
