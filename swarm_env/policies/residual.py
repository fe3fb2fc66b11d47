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
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.policies.base import TEACHERS, teacher_policy

__all__ = ["PlusTeacher", "check_residual_to", "teacher_vec_env"]


def check_residual_to(residual_to: Any, warm_start: Any) -> None:
    """Raise a ValueError naming ``TrainConfig.residual_to`` or ``warm_start`` if they do not go together."""
    if residual_to is None:
        return
    if residual_to not in TEACHERS:
        raise ValueError(f"residual_to must be one of {list(TEACHERS)} or None, got {residual_to!r}")
    if warm_start not in (None, residual_to):
        raise ValueError(
            f"warm_start must be None or the residual_to controller ({residual_to!r}), got {warm_start!r}: a warm start "
            f"with residual_to fits the critic to that controller's returns (set residual_to=None to clone {warm_start!r})"
        )


class PlusTeacher:
    """``policy(obs) + teacher(obs)``: a trained correction and the hand-written controller it corrects
    (batched, observations (swarms, robots, obs_dim)); ``residual`` is the policy's."""

    def __init__(self, policy: Any, teacher: str) -> None:
        self.policy, self.teacher_name = policy, teacher
        self.teacher = teacher_policy(teacher)
        self.residual = bool(getattr(policy, "residual", False))

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.asarray(self.policy(obs), dtype=np.float64) + self.teacher(obs)

    def __repr__(self) -> str:
        return f"PlusTeacher({self.policy!r}, {self.teacher_name!r})"


def teacher_vec_env(venv: Any, teacher: str) -> Any:
    """``venv`` (an SB3 VecEnv with raw observations) whose actions are added to ``teacher``'s action
    at the observation the action answers (after an auto-reset: the new episode's first)."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    act = teacher_policy(teacher)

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
            self.venv.step_async(np.asarray(actions, dtype=np.float64) + act(self._obs))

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
