"""The arguments of a training (:class:`TrainConfig`, ``swarm-env train``'s flags) and the defaults that
follow the hand-written controller a policy corrects (:data:`RECIPES`); :mod:`swarm_env.training` runs them.
Needs no torch: the command line reads the defaults from here."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

from swarm_env.control import check_condition
from swarm_env.policies.residual import DEFAULT_CORRECTION_SCALE

__all__ = ["EVAL_GAMMAS", "RECIPES", "TRAIN_REWARD", "TrainConfig", "default_teacher", "recipe"]


#: SB3's SAC's initial log standard deviation, which a SAC training keeps unless told otherwise.
SAC_LOG_STD_INIT = -3.0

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
#: steps after the tear), bounds the correction at 0.1 action units, penalizes only the filter's change
#: beyond the dock's own and explores with a standard deviation of e^-1.5 of that bound. The noise trades
#: one gamma against another: dock's plan at gamma 1 passes its 16th robot just in time, and wider noise
#: (e^-1), which can only cost that plan, taught the mean correction to slow the queue and lose a robot
#: there, while narrower noise (e^-2) left the convoy at gamma 5 and 20 nearly as it was and tore a seed's
#: swarm in 2 of 20 episodes at gamma 20; e^-1.5 is the one of the three whose five seeds all meet the
#: protocol's targets at gamma >= 1 (docs/rl.md: runs ``ppo-row7``, ``ppo-std1``, ``ppo-std2``, which
#: correct dock before its row followed gamma).
RECIPES: dict[str, dict[str, Any]] = {
    "dock": {
        "observe_situation": True,
        "correction_scale": 0.1,
        "penalty_beyond_teacher": True,
        "intervention_penalty": 100.0,
        "discount": 0.999,
        "log_std_init": -1.5,
        "reward": {"torn": 0.0, "fragmentation": 0.0, "isolation": 0.0, "cohesion": 0.0},
    },
    "convoy": {
        "observe_situation": False,
        "correction_scale": DEFAULT_CORRECTION_SCALE,
        "penalty_beyond_teacher": False,
        "intervention_penalty": 50.0,
        "discount": 0.99,
        "log_std_init": -1.0,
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
    on the gap task with Case 1's swarm when ``gamma`` reaches the gammas where dock docks (0.4-3.5),
    :class:`~swarm_env.policies.ConvoyPolicy` otherwise; the fields left at None take its
    :data:`RECIPES` defaults). None: the policy's action alone. See
    :mod:`swarm_env.policies.residual`. With it, ``warm_start`` must be None or the same controller (its
    warm start then fits only the critic, to the controller's returns, and the correction to 0)"""
    correction_scale: float | dict[str, float] | None = None
    """with ``residual_to``: the robots receive the controller's action plus this times the policy's (in
    [-1, 1]), so the correction is at most this many action units per axis (None: 0.1 for dock, 0.3 else: the
    policy adjusts the controller rather than replacing it); or one per mode of a controller that has
    several, e.g. ``{"dock": 0.1, "convoy": 0.3}`` (:class:`~swarm_env.policies.residual.Correction`)"""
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
    log_std_init: float | None = None
    """initial log standard deviation of PPO's Gaussian actions, in the policy's action units (before
    ``correction_scale``; None: the ``residual_to`` controller's :data:`RECIPES` value, -1.5 for dock, -1 else,
    and SB3's -3 for SAC;
    -1 is std 0.37 action units = 12 N uncorrected, so the first rollouts explore without tearing every swarm
    apart; SB3's default 0 is 32 N, eight times the base model's force)"""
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
                                         "intervention_penalty", "discount", "log_std_init")  # fmt: skip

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
            defaults.update(log_std_init=RECIPES["convoy"]["log_std_init"])  # noise in whole actions, not a correction's
        if out.gamma is None:
            defaults.update(penalty_beyond_teacher=False)
            out.intervention_penalty = 0.0
        if out.algo == "sac":  # SB3's SAC starts its noise at -3 (its default)
            defaults.update(log_std_init=SAC_LOG_STD_INIT)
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
        self._validate_controller()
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

    def _validate_controller(self) -> None:
        """:meth:`validate`'s part on the hand-written controller corrected or cloned, and what follows it."""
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
