"""A learned policy as a correction to a hand-written one (residual policy learning).

With ``TrainConfig.residual_to = "convoy"`` the robots receive the hand-written controller's action
plus the policy's: training sees the sum through :func:`teacher_vec_env` (below SB3's VecNormalize,
so the teacher reads raw observations) and a trained run adds the teacher back at evaluation
(:class:`PlusTeacher`, used by :class:`~swarm_env.policies.RunPolicy`). PPO then starts at the
teacher (its correction starts at about 0), where a cloned policy starts at an approximation of it:
the convoy's gates are sharp functions of the neighbours' distances, which a small MLP fits only
roughly. This is residual policy learning (Silver et al. 2018, "Residual Policy Learning";
Johannink et al. 2019, "Residual Reinforcement Learning for Robot Control"). The actions add in
the pipeline's action units, on top of the base model when ``residual`` is also set.

``correction_scale`` bounds the correction: the robots receive ``teacher + scale * a`` with the
policy's action ``a`` in its action space [-1, 1], so a correction of at most ``scale`` action units
per axis (1: as large as the teacher's own push). A teacher that acts as several controllers by the
state (dock docks at some gammas and is the convoy at the others: its :attr:`~DockPolicy.MODES`) can
take one scale per mode, ``{"dock": 0.1, "convoy": 0.3}``: each robot's correction is bounded by the
scale of the mode its teacher is in at that observation. As the policy's exploration noise is in its
own action units, the scale also sets how far the robots explore in each mode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.policies.teachers import TEACHERS, teacher_policy

__all__ = [
    "DEFAULT_CORRECTION_SCALE",
    "Correction",
    "PlusTeacher",
    "check_correction_scale",
    "check_residual_to",
    "format_scale",
    "teacher_modes",
    "teacher_record",
    "teacher_vec_env",
]


#: ``TrainConfig.correction_scale``'s default when correcting the convoy (and the only scale without a
#: controller to correct): a correction of at most 0.3 action units per axis.
#: On one seed's screen (20 episodes per gamma) it beat 1 at gamma 1 and 20 (success 0.44 / 0.94
#: against 0.26 / 0.80) and 0.5 at gamma 20 (0.74), level with 0.5 at gamma 1 (0.45); docs/rl.md has
#: the five seeds.
DEFAULT_CORRECTION_SCALE = 0.3


def teacher_modes(name: str) -> tuple[str, ...]:
    """The modes of the hand-written controller ``name`` (one of :data:`TEACHERS`): its ``MODES`` (dock:
    "dock", "convoy"), else its one mode, its name."""
    return tuple(getattr(teacher_policy(name), "MODES", (name,)))


def check_correction_scale(scale: Any, residual_to: Any = "convoy") -> float | dict[str, float]:
    """``scale`` as a float (or, per mode of the ``residual_to`` controller, a dict of floats in the order of its
    modes: see the module), or a ValueError naming ``correction_scale`` (numbers > 0; other than its default only
    with a ``residual_to`` controller: without one nothing is scaled)."""
    if isinstance(scale, dict):
        if residual_to is None or residual_to not in TEACHERS:
            raise ValueError(f"correction_scale per mode needs a residual_to controller, got {residual_to!r} and {scale!r}")
        modes = teacher_modes(residual_to)
        if set(scale) != set(modes):
            raise ValueError(
                f"correction_scale per mode of {residual_to!r} needs one scale for each of its modes {list(modes)}, got {scale!r}"
            )
        return {mode: _one_scale(scale[mode], scale) for mode in modes}
    scale = _one_scale(scale, scale)
    if residual_to is None and scale != DEFAULT_CORRECTION_SCALE:
        raise ValueError(
            f"correction_scale bounds the correction added to the residual_to controller; without one (residual_to none) "
            f"it must stay {DEFAULT_CORRECTION_SCALE} (got {scale!r})"
        )
    return scale


def _one_scale(value: Any, given: Any) -> float:
    """One scale as a float, or a ValueError naming ``correction_scale`` and what was ``given``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"correction_scale must be a number > 0 (action units) or one per mode, got {given!r}")
    return float(value)


def format_scale(scale: Any) -> str:
    """``scale`` as a reader sees it: "0.1", or per mode "0.1 docking, 0.3 as the convoy"."""
    if isinstance(scale, dict):
        return ", ".join(f"{v:g} {'docking' if k == 'dock' else 'as the ' + k}" for k, v in scale.items())
    return f"{scale:g}"


def check_residual_to(residual_to: Any, warm_start: Any) -> None:
    """Raise a ValueError naming ``TrainConfig.residual_to`` or ``warm_start`` if they do not go together."""
    if residual_to is None:
        return
    if residual_to not in TEACHERS:
        raise ValueError(f"residual_to must be one of {list(TEACHERS)} or None, got {residual_to!r}")
    if warm_start not in (None, residual_to):
        raise ValueError(
            f"warm_start must be the residual_to controller ({residual_to!r}) or none, got {warm_start!r}: a warm start "
            f"with residual_to fits the critic to that controller's returns (set residual_to none to clone {warm_start!r})"
        )


class Correction:
    """``teacher(obs) + scale * clip(a, -1, 1)``: the hand-written controller ``teacher`` (batched) and a
    correction ``a`` bounded by ``scale`` (a number, or one per mode of the teacher: the scale of the mode each
    robot's teacher is in at ``obs``). What training adds (:func:`teacher_vec_env`) and a trained run adds
    back (:class:`PlusTeacher`) is this one sum. ``params``: the teacher's (:func:`teacher_policy`)."""

    def __init__(self, teacher: str, scale: Any = 1.0, params: dict[str, Any] | None = None) -> None:
        self.teacher_name = teacher
        self.teacher = teacher_policy(teacher, params)
        self.scale = check_correction_scale(scale, teacher)
        #: the scale of each mode, in the order of the teacher's modes (its ``mode(obs)`` indexes it)
        self._scales = np.array(list(self.scale.values())) if isinstance(self.scale, dict) else None

    def scale_at(self, obs: NDArray[Any]) -> float | NDArray[np.float64]:
        """The bound of each robot's correction at ``obs``: the scale, or per mode (obs.shape[:-1] + (1,))."""
        if self._scales is None:
            return self.scale  # type: ignore[return-value]
        mode = self.teacher.mode(obs) if len(self._scales) > 1 else np.zeros(np.shape(obs)[:-1], dtype=int)
        return self._scales[mode][..., None]  # type: ignore[no-any-return]

    def add(self, obs: NDArray[Any], own: NDArray[Any], correction: Any) -> NDArray[np.float64]:
        """``own`` (the teacher's action at ``obs``) plus the bounded ``correction``."""
        a = np.clip(np.asarray(correction, dtype=np.float64), -1.0, 1.0)
        return np.asarray(own, dtype=np.float64) + self.scale_at(obs) * a

    def __call__(self, obs: NDArray[Any], correction: Any) -> NDArray[np.float64]:
        return self.add(obs, self.teacher(obs), correction)


class PlusTeacher:
    """``teacher(obs) + scale * clip(policy(obs), -1, 1)``: a trained correction and the hand-written
    controller it corrects (batched, observations (swarms, robots, obs_dim); :class:`Correction`);
    ``residual`` is the policy's. ``params``: the teacher's (:func:`~swarm_env.policies.teacher_policy`)."""

    def __init__(self, policy: Any, teacher: str, scale: Any = 1.0, params: dict[str, Any] | None = None) -> None:
        self.policy, self.teacher_name = policy, teacher
        self.correction = Correction(teacher, scale, params)
        self.teacher, self.scale = self.correction.teacher, self.correction.scale
        self.residual = bool(getattr(policy, "residual", False))

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return self.correction(obs, self.policy(obs))

    def __repr__(self) -> str:
        return f"PlusTeacher({self.policy!r}, {self.teacher_name!r})"


def teacher_record(name: str) -> dict[str, Any]:
    """config.json's record of the teacher ``name`` as :func:`teacher_vec_env` builds it: its name and
    params (the convoy's gate distances), so that a run keeps the controller it was trained to correct."""
    params = getattr(teacher_policy(name), "params", None)
    return {"name": name, "params": params() if params is not None else {}}


def teacher_vec_env(
    venv: Any, teacher: str, scale: Any = 1.0, params: dict[str, Any] | None = None, penalty_beyond_teacher: bool = False
) -> Any:
    """``venv`` (an SB3 VecEnv with raw observations) whose actions, clipped to [-1, 1] and times
    ``scale`` (a number or one per mode: :class:`Correction`), are added to ``teacher``'s action at the
    observation the action answers (after an auto-reset: the new episode's first). ``penalty_beyond_teacher``:
    the intervention penalty counts only the filter's change beyond what it makes of the teacher's own action
    (``venv`` must have ``set_penalty_reference``, as :class:`~swarm_env.rl.RobotSlotVecEnv` has)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    plus = Correction(teacher, scale, params)
    if not isinstance(penalty_beyond_teacher, bool):
        raise TypeError(f"penalty_beyond_teacher must be True or False, got {penalty_beyond_teacher!r}")
    if penalty_beyond_teacher and not hasattr(venv, "set_penalty_reference"):
        raise TypeError(f"penalty_beyond_teacher needs a VecEnv with set_penalty_reference (RobotSlotVecEnv), got {venv!r}")
    set_reference = venv.set_penalty_reference if penalty_beyond_teacher else None

    class TeacherVecEnv(VecEnvWrapper):  # type: ignore[misc]
        teacher_name = teacher

        def __init__(self, inner: Any) -> None:
            super().__init__(inner)
            self._obs: Any = None

        def reset(self) -> Any:
            self._obs = self.venv.reset()
            return self._obs

        def step_async(self, actions: Any) -> None:
            if self._obs is None:
                raise RuntimeError("step_async() before reset()")
            own = plus.teacher(self._obs)
            self.venv.step_async(plus.add(self._obs, own, actions))
            if set_reference is not None:  # after the actions were taken: a refused step leaves no reference behind
                set_reference(own)

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            self._obs = obs
            return obs, rewards, dones, infos

    return TeacherVecEnv(venv)


def wrapped_teacher(venv: Any) -> str | None:
    """The teacher a :func:`teacher_vec_env` somewhere in ``venv``'s wrappers adds, or None."""
    env = venv
    while env is not None:
        name = getattr(type(env), "teacher_name", None)
        if name is not None:
            return str(name)
        env = getattr(env, "venv", None)
    return None
