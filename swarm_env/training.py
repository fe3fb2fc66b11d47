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
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, cast

import numpy as np

from swarm_env.control import check_condition
from swarm_env.policies.residual import DEFAULT_CORRECTION_SCALE, teacher_record
from swarm_env.policies.sb3 import LivePolicy, RunPolicy, load_policy, run_state, task_from_spec
from swarm_env.tasks import TASK_EPISODE_STEPS
from swarm_env.train_callbacks import EVAL_SEED, PROGRESS_COLUMNS, evaluator, progress_logger

__all__ = [
    "EVAL_GAMMAS",
    "PROGRESS_COLUMNS",
    "TASK_EPISODE_STEPS",
    "LivePolicy",
    "RunPolicy",
    "TrainConfig",
    "load_policy",
    "task_from_spec",
    "train",
    "train_seeds",
]


#: The gammas of the evaluation during training (and of the documented results).
EVAL_GAMMAS = (0.5, 1.0, 5.0, 20.0)

#: The training's reward weights that differ from the tasks' defaults when the policy corrects the convoy (or
#: nothing): a swarm that tears loses at once as much as its passing would earn.
TRAIN_REWARD = {"torn": 10_000.0}

#: The training defaults that follow the controller the policy corrects (``TrainConfig.residual_to``; the
#: convoy's for any other, or none): the fields a TrainConfig leaves at None (``reward``: "auto") take them.
#: The dock controller tears the swarm through the gap and joins it again late in the episode, so its
#: training drops the terms that charge a tear or a robot alone on the way (``torn``, ``fragmentation``,
#: ``isolation``) or the row's spacing (``cohesion``): the success term alone counts whether the swarm is
#: joined again. It discounts less (0.999: a horizon of about 1000 steps, the episode, for a rejoin some 800
#: steps after the tear), bounds the correction at 0.1 action units and penalizes only the filter's change
#: beyond the dock's own (docs/rl.md, runs ``ppo``).
RECIPES: dict[str, dict[str, Any]] = {
    "dock": {
        "observe_situation": True,
        "correction_scale": 0.1,
        "penalty_beyond_teacher": True,
        "intervention_penalty": 100.0,
        "discount": 0.999,
        "reward": {"torn": 0.0, "fragmentation": 0.0, "isolation": 0.0, "cohesion": 0.0},
    },
    "convoy": {
        "observe_situation": False,
        "correction_scale": DEFAULT_CORRECTION_SCALE,
        "penalty_beyond_teacher": False,
        "intervention_penalty": 50.0,
        "discount": 0.99,
        "reward": TRAIN_REWARD,
    },
}


def default_teacher(task: str, gamma: Any = "0.5:20", case: int = 1) -> str:
    """The controller a training corrects by default: dock on the gap task with Case 1's swarm (the one
    its geometry is built for) when the training's gammas reach the range where it docks
    (:attr:`DockPolicy.gammas <swarm_env.policies.DockPolicy>`: elsewhere it is the convoy), else the convoy."""
    from swarm_env.control import GammaRange
    from swarm_env.policies.dock import DockPolicy

    if task != "gap" or case != 1:
        return "convoy"
    try:
        g = _control_gamma(gamma)
    except (TypeError, ValueError):  # validate() names a bad gamma
        return "convoy"
    if g is None:
        return "convoy"
    low, high = (g.low, g.high) if isinstance(g, GammaRange) else (float(g), float(g))
    lo, hi = DockPolicy().gammas
    return "dock" if low <= hi and high >= lo else "convoy"


def recipe(controller: str | None) -> dict[str, Any]:
    """The training defaults for a policy that corrects (or, without one, starts as) ``controller``
    (:data:`RECIPES`; the convoy's for any other controller or none), the reward weights a fresh dict."""
    out = dict(RECIPES.get(str(controller), RECIPES["convoy"]))
    out["reward"] = dict(out["reward"])
    return out


@dataclass
class TrainConfig:
    """Arguments of :func:`train` (and of ``swarm-env train``)."""

    task: str = "gap"
    """task name: gap, periodic, source"""
    algo: str = "ppo"
    """ppo or sac"""
    timesteps: int = 15_000_000
    """robot-steps to train for (every slot of the VecEnv counts)"""
    gamma: float | str | None = "0.5:20"
    """CBF parameter of the filter behind which the policy trains: a number, a range "LOW:HIGH"
    (log-uniform per swarm episode; the policy sees its gamma in the gap task's observation), or None (no filter)"""
    intervention_penalty: float | None = None
    """subtracted times ||u_safe - u_nominal|| / action_scale from each robot's reward: learn to need the filter less
    (None: the ``residual_to`` controller's :data:`RECIPES` value, 100 for dock, 50 else; 0 without the filter)"""
    condition: str = "sampled"
    """CBF condition: sampled (exact under the zero-order hold) or paper (eq. 12)"""
    residual: bool = False
    """actions are corrections to the base model (eq. 14 behind the filter); off by default: the policy
    corrects the ``residual_to`` controller instead, which needs the filter less than the base model does"""
    num_swarms: int = 32
    """swarms simulated together (slots = num_swarms x robots: 640 for Case 1)"""
    seed: int = 0
    """seed of the environment and the learner"""
    out: str = "runs/gap-ppo"
    """run folder"""
    max_episode_steps: int | None = None
    """episode length in control periods (default per task: TASK_EPISODE_STEPS)"""
    n_steps: int = 64
    """PPO rollout length per slot (64 x 640 slots = 40960 transitions per update)"""
    batch_size: int = 8192
    """minibatch size"""
    n_epochs: int = 5
    """PPO epochs per update"""
    target_kl: float | None = 0.01
    """stop an update's epochs once the approximate KL of the policy's move exceeds 1.5 x this (SB3's rule;
    None: all epochs; PPO only). Keeps the warm-started policy from being undone by one update"""
    learning_rate: float = 3e-4
    """learning rate"""
    discount: float | None = None
    """the RL discount factor (PPO's and VecNormalize's gamma; not the CBF's; None: the ``residual_to``
    controller's :data:`RECIPES` value, 0.999 for dock, 0.99 else)"""
    reward: dict[str, float] | str | None = "auto"
    """task reward weights that differ from the task's defaults (``RewardWeights`` fields; None: the
    task's own; "auto": the ``residual_to`` controller's :data:`RECIPES` weights). For the convoy ``torn`` =
    10000, the success weight: a swarm that tears loses at once as much as its passing would earn (the
    task's default 0 leaves tearing to the per-step fragmentation term, which a swarm that tears late
    barely feels); for dock, which tears and joins again by design, no torn, fragmentation, isolation or
    cohesion term. A registered task whose class takes no ``reward`` trains on its own reward under "auto"."""
    warm_start: str | None = "auto"
    """clone this hand-written controller into the policy (actions and the critic's returns) before PPO:
    "auto" (the default: the ``residual_to`` controller, convoy without one), "convoy" (the field push
    gated to keep the neighbours, :class:`~swarm_env.policies.ConvoyPolicy`; with residual actions the
    robots start as the convoy+base baseline), "field" (one action unit along the field: field+base)
    or None (start at a zero action). See :mod:`swarm_env.policies.cloning`"""
    residual_to: str | None = "auto"
    """train the policy as a correction to this hand-written controller ("convoy", "field" or "dock", which
    needs ``observe_situation``): the robots
    receive its action plus the policy's (on top of the base model with ``residual``), in training and in
    every later use of the run; PPO starts exactly at it ("auto", the default: :class:`~swarm_env.policies.DockPolicy`
    on the gap task, :class:`~swarm_env.policies.ConvoyPolicy` on the others; the fields left at None take its
    :data:`RECIPES` defaults). None: the policy's action alone. See
    :mod:`swarm_env.policies.residual`. With it, ``warm_start`` must be None or the same controller (its
    warm start then fits only the critic, to the controller's returns, and the correction to 0)"""
    correction_scale: float | None = None
    """with ``residual_to``: the robots receive the controller's action plus this times the policy's (in
    [-1, 1]), so the correction is at most this many action units per axis (None: 0.1 for dock, 0.3 else: the
    policy adjusts the controller rather than replacing it)"""
    penalty_beyond_teacher: bool | None = None
    """with ``residual_to`` and an intervention penalty: penalize only the filter's change beyond what it
    makes of the ``residual_to`` controller's own action at the same state (one more filter solve per step),
    so that the policy is not pushed below the filter use its controller needs (None: on for dock, off else
    and without the filter)"""
    observe_situation: bool | None = None
    """append each robot's position relative to the task's origin and the swarm's clock to the observation
    (:attr:`~swarm_env.tasks.Task.observe_situation`); the ``"dock"`` controller needs it (None: on for dock)"""
    warm_start_steps: int | None = None
    """vector steps the warm start's teacher runs to collect its states (None: one episode, at most a
    quarter of the budget's vector steps)"""
    log_std_init: float = -1.0
    """initial log standard deviation of PPO's Gaussian actions (-1: std 0.37 action units = 12 N, so the first
    rollouts explore without tearing every swarm apart; SB3's default 0 is 32 N, eight times the base model's force)"""
    normalize: bool = True
    """VecNormalize observations and rewards (statistics saved with the model)"""
    torch_threads: int = 1
    """torch CPU threads (1 is fastest on 2 shared cores: the model is small)"""
    progress: bool = True
    """show a progress bar"""
    case: int = 1
    """the paper's case whose swarm trains (1, 2 or 3)"""
    eval_every: int | None = None
    """robot-steps between deterministic evaluations (None: timesteps / 5; 0: none)"""
    eval_episodes: int = 4
    """episodes per gamma of each evaluation during training"""
    eval_gammas: tuple[float, ...] = EVAL_GAMMAS
    """gammas of the evaluation during training"""
    cbf_condition: dataclasses.InitVar[str | None] = None
    """former name of ``condition`` (deprecated)"""

    def __post_init__(self, cbf_condition: str | None) -> None:
        if cbf_condition is not None:
            from swarm_env.control import warn_deprecated

            warn_deprecated("TrainConfig(cbf_condition=...) is renamed condition=...; the old name goes in the next release")
            self.condition = cbf_condition

    #: The fields a config may leave to the controller the policy corrects (None; ``residual_to`` and ``reward``: "auto").
    FOLLOW: ClassVar[tuple[str, ...]] = ("observe_situation", "correction_scale", "penalty_beyond_teacher",
                                         "intervention_penalty", "discount")  # fmt: skip

    def is_resolved(self) -> bool:
        """Whether every field left to the controller corrected holds its value (see :meth:`resolved`)."""
        auto = "auto" in (self.residual_to, self.reward, self.warm_start)
        return not auto and all(getattr(self, name) is not None for name in self.FOLLOW)

    def resolved(self) -> TrainConfig:
        """A copy whose fields left to the controller corrected hold their values: ``residual_to`` "auto" (see
        :func:`default_teacher`), then the :data:`RECIPES` values of the controller it corrects (or, without one,
        starts as) for the fields left at None and ``reward`` "auto", and ``warm_start`` "auto". Without the filter
        (``gamma`` None) nothing intervenes: no intervention penalty. :func:`train` runs, and config.json records,
        this copy; resolving late, not at construction, lets ``dataclasses.replace`` change the controller or the
        task of a config and its defaults follow."""
        out = dataclasses.replace(self)
        if out.residual_to == "auto":
            out.residual_to = default_teacher(str(out.task), out.gamma, out.case)
        warm = out.resolved_warm_start()
        out.warm_start = warm
        defaults = recipe(out.residual_to if out.residual_to is not None else warm)
        if out.residual_to is None:  # no controller to correct: nothing to scale, nothing beyond it to penalize
            defaults.update(correction_scale=DEFAULT_CORRECTION_SCALE, penalty_beyond_teacher=False)
        if out.gamma is None:
            defaults.update(penalty_beyond_teacher=False)
            out.intervention_penalty = 0.0
        if out.intervention_penalty is not None and not out.intervention_penalty:
            defaults.update(penalty_beyond_teacher=False)  # nothing to penalize beyond the controller's
        for name in self.FOLLOW:
            if getattr(out, name) is None:
                setattr(out, name, defaults[name])
        if out.reward == "auto":
            from swarm_env.tasks import TASKS

            out.reward = defaults["reward"] if out.task in TASKS and _takes_reward(str(out.task)) else None
        return out

    def resolved_warm_start(self) -> str | None:
        """``warm_start`` with "auto" resolved: the ``residual_to`` controller, convoy without one."""
        if self.warm_start == "auto":
            if self.residual_to == "auto":
                return default_teacher(str(self.task), self.gamma, self.case)
            return "convoy" if self.residual_to is None else self.residual_to
        return self.warm_start

    def control_gamma(self) -> Any:
        """``gamma`` as the control spec takes it (a number, a :class:`~swarm_env.control.GammaRange` or None)."""
        return _control_gamma(self.gamma)

    def validate(self) -> None:
        """Raise a ValueError naming the first field out of its range (of :meth:`resolved`'s copy)."""
        from swarm_env.tasks import TASKS

        if not self.is_resolved():
            self.resolved().validate()
            return
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)}, got {self.task!r}")
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"algo must be 'ppo' or 'sac', got {self.algo!r}")
        check_condition(self.condition)
        if self.case not in (1, 2, 3) or isinstance(self.case, bool):
            raise ValueError(f"case must be 1, 2 or 3 (the paper's swarms), got {self.case!r}")
        self.control_gamma()  # raises on a bad gamma or range
        if isinstance(self.intervention_penalty, bool) or not isinstance(self.intervention_penalty, int | float):
            raise ValueError(f"intervention_penalty must be a number >= 0, got {self.intervention_penalty!r}")
        if not (math.isfinite(self.intervention_penalty) and self.intervention_penalty >= 0):
            raise ValueError(f"intervention_penalty must be a number >= 0, got {self.intervention_penalty!r}")
        every = self.eval_every
        if every is not None and (isinstance(every, bool) or not isinstance(every, int) or every < 0):
            raise ValueError(f"eval_every must be an int >= 0 or None, got {self.eval_every!r}")
        if isinstance(self.eval_episodes, bool) or not isinstance(self.eval_episodes, int) or self.eval_episodes < 1:
            raise ValueError(f"eval_episodes must be an int >= 1, got {self.eval_episodes!r}")
        for name in ("timesteps", "num_swarms", "n_steps", "batch_size", "n_epochs", "torch_threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if self.max_episode_steps is not None and (not isinstance(self.max_episode_steps, int) or self.max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be an int >= 1 or None, got {self.max_episode_steps!r}")
        from swarm_env.policies.cloning import warm_start_teacher
        from swarm_env.policies.residual import check_correction_scale, check_residual_to

        check_residual_to(self.residual_to, None)  # its name first: "auto" made it the warm start's too
        warm = self.resolved_warm_start()
        if warm is not None:
            warm_start_teacher(warm)  # raises on an unknown teacher
        check_residual_to(self.residual_to, warm)
        check_correction_scale(self.correction_scale, self.residual_to)
        if not isinstance(self.penalty_beyond_teacher, bool):
            raise ValueError(f"penalty_beyond_teacher must be True or False, got {self.penalty_beyond_teacher!r}")
        if self.penalty_beyond_teacher and self.gamma is None:
            raise ValueError("penalty_beyond_teacher needs the safety filter (gamma is None: nothing intervenes)")
        if self.penalty_beyond_teacher and (self.residual_to is None or not self.intervention_penalty):
            raise ValueError(
                "penalty_beyond_teacher needs a residual_to controller and an intervention_penalty > 0 (it counts the "
                f"filter's change beyond the controller's), got residual_to={self.residual_to!r}, "
                f"intervention_penalty={self.intervention_penalty!r}"
            )
        if not isinstance(self.observe_situation, bool):
            raise ValueError(f"observe_situation must be True or False, got {self.observe_situation!r}")
        if "dock" in (self.residual_to, warm) and self.task != "gap":
            raise ValueError(f"the dock controller is built for the gap task, got task {self.task!r}")
        if "dock" in (self.residual_to, warm) and not self.observe_situation:
            raise ValueError(
                "the dock controller reads each robot's position: set observe_situation, or correct the convoy "
                "on the local observation (residual_to convoy)"
            )
        n = self.warm_start_steps
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ValueError(f"warm_start_steps must be an int >= 1 or None, got {n!r}")
        if n is not None and warm is None:
            raise ValueError("warm_start_steps is set but warm_start is None: set a warm_start or drop warm_start_steps")
        std = self.log_std_init
        if isinstance(std, bool) or not isinstance(std, int | float) or not math.isfinite(std):
            raise ValueError(f"log_std_init must be a finite number, got {self.log_std_init!r}")
        if self.reward is not None:
            from swarm_env.tasks import RewardWeights

            if not isinstance(self.reward, dict):
                raise ValueError(f"reward must be a dict of RewardWeights fields, got {self.reward!r}")
            allowed = sorted(RewardWeights.__dataclass_fields__)
            unknown = set(self.reward) - set(allowed)
            if unknown:
                raise ValueError(f"reward has unknown weights {sorted(unknown)}; allowed: {allowed}")
            RewardWeights(**self.reward)
            if not _takes_reward(self.task):
                raise ValueError(f"reward is set but task {self.task!r} takes no reward weights (its class has no reward=)")
        kl = self.target_kl
        if kl is not None and (isinstance(kl, bool) or not isinstance(kl, int | float) or not (math.isfinite(kl) and kl > 0)):
            raise ValueError(f"target_kl must be a finite number > 0 or None, got {kl!r}")
        if isinstance(self.discount, bool) or not isinstance(self.discount, int | float) or not 0 < self.discount < 1:
            raise ValueError(f"discount must be in (0, 1), got {self.discount!r}")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")


def _control_gamma(gamma: Any) -> Any:
    """A TrainConfig gamma as the control spec takes it: a number, a GammaRange, or None."""
    from swarm_env.control import ControlSpec, GammaRange

    if isinstance(gamma, str):
        value: Any = GammaRange.parse(gamma) if ":" in gamma else None
        if value is None:
            try:
                value = float(gamma)
            except ValueError:
                raise ValueError(f"gamma must be a number > 0, a range LOW:HIGH (e.g. 0.5:20) or None, got {gamma!r}") from None
        gamma = value
    return ControlSpec(gamma=gamma).gamma  # validated there


def _takes_reward(task: str) -> bool:
    """Whether the task class registered as ``task`` takes ``reward=`` (the built-in ones do)."""
    import inspect

    from swarm_env.tasks import TASKS

    return "reward" in inspect.signature(TASKS[task]).parameters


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
    return SAC("MlpPolicy", venv, batch_size=cfg.batch_size, buffer_size=200_000, learning_starts=starts, **common)


def _run_info(cfg: TrainConfig, env: Any, task: Any, steps: int, model: Any, wall: float, episodes: int) -> dict[str, Any]:
    """config.json: everything needed to rebuild the env and run the policy as trained."""
    import swarm_env

    cfg = cfg.resolved()

    _, torch = _sb3()
    return {
        # a registered task without reward= trains on its own reward: the record says so (reward None)
        "train": {**dataclasses.asdict(cfg), **({} if _takes_reward(cfg.task) else {"reward": None})},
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

        scale, beyond = cast(float, cfg.correction_scale), bool(cfg.penalty_beyond_teacher)  # resolved at construction
        inner = teacher_vec_env(env, cfg.residual_to, scale, penalty_beyond_teacher=beyond)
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


def train_seeds(cfg: TrainConfig, seeds: list[int]) -> list[Path]:
    """Train one run per seed, in ``cfg.out/seed{N}`` (the protocol's several training seeds); a seed
    whose folder already holds a model is kept (an interrupted call resumes with the next seed)."""
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct ints, got {seeds!r}")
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
