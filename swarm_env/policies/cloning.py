"""Behaviour cloning of a hand-written controller into a stable-baselines3 policy: the warm start of
``swarm-env train --warm-start``.

Why a warm start. On the gap task the success of "base model + alpha x a push along the field" is
not monotone in alpha at gamma 5 (docs/rl.md, measured on its 20 start states): the base model
(alpha 0) passes 0.19 of the robots and never tears the swarm; alpha 0.25 and 0.5 pass 0.16 and 0.09
and tear it in 75 % and 90 % of the episodes; alpha 1 (``field+base``) passes 0.75. A policy that
starts at the base model (a residual of 0) and follows the policy gradient meets that valley first
and stays before it. Cloning a controller beyond it starts PPO there: ``field`` or ``convoy``
(:class:`~swarm_env.policies.ConvoyPolicy`: the push gated to keep the neighbours, which tears the
swarm less and leans on the filter less than ``field+base``). The training's default goes further:
it corrects a hand-written controller itself (``TrainConfig.residual_to``: dock on the gap task, the
convoy elsewhere; :mod:`swarm_env.policies.residual`), as a cloned controller is only a rough copy of
its sharp gates; its warm start then fits the critic alone (the correction's target is 0). The
learned policy is compared with its teacher in every evaluation.

Written by hand: SB3 has no behaviour-cloning step, and the ``imitation`` package's behaviour
cloning fits the actor only (by likelihood), not the critic to the teacher's returns, which this warm
start needs; the fit here is a few lines of supervised learning on the policy's own mean action and
value, without another dependency.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.policies.teachers import TEACHERS, teacher_policy

__all__ = ["WARM_STARTS", "CloneResult", "clone_into", "warm_start_teacher"]

#: Teachers of the warm start, by name (the evaluation's hand-written baselines).
WARM_STARTS = TEACHERS


@dataclass(frozen=True)
class CloneResult:
    """What the warm start did: the teacher, the samples it fitted (all of them for the actions, those
    far enough from a cut episode for the values), and the mean squared errors after the fit (over up
    to 65 536 of the samples; ``value_mse`` None where no critic was fitted: SAC, or no sample far
    enough from a cut)."""

    teacher: str
    samples: int
    value_samples: int
    iterations: int
    mse: float
    value_mse: float | None

    def as_dict(self) -> dict[str, Any]:
        return {f: getattr(self, f) for f in ("teacher", "samples", "value_samples", "iterations", "mse", "value_mse")}


def warm_start_teacher(name: str) -> Callable[[NDArray[np.float32]], NDArray[np.float64]]:
    """The teacher of ``name`` as a function of raw observations (..., obs_dim) to actions (..., 2).

    ``"convoy"``: :class:`~swarm_env.policies.ConvoyPolicy`, the field push gated to keep the
    neighbours (the evaluation's ``convoy`` baseline; ``convoy+base`` in residual mode).
    ``"field"``: one action unit along the observed field direction (entries 2, 3), the
    evaluation's ``field`` baseline (``field+base`` in residual mode).
    """
    if name not in WARM_STARTS:
        raise ValueError(
            f"warm_start must be one of {list(WARM_STARTS)}, 'auto' (the residual_to controller) or None, got {name!r}"
        )
    return teacher_policy(name)


def _zero_actions(obs: NDArray[np.float32]) -> NDArray[np.float64]:
    """No correction: the actions of a teacher that the VecEnv already adds (``residual_to``)."""
    return np.zeros((*np.shape(obs)[:-1], 2))


def _discounted_returns(venv: Any, rewards: NDArray[np.float64], dones: NDArray[np.bool_], discount: float) -> NDArray[Any]:
    """Per step and slot (steps, slots): the discounted sum of the rewards to the episode's end (or
    to the collection's end), normalised as the VecNormalize wrapper hands them to the learner."""
    if hasattr(venv, "normalize_reward"):  # scaled (and clipped) by the return statistics, as PPO sees them
        rewards = np.asarray(venv.normalize_reward(rewards), dtype=np.float64)
    out = np.empty_like(rewards)
    acc = np.zeros(rewards.shape[1])
    for t in range(len(rewards) - 1, -1, -1):
        acc = rewards[t] + discount * acc * ~dones[t]
        out[t] = acc
    return out


def _far_from_cuts(terminated: NDArray[np.bool_], cut: NDArray[np.bool_], horizon: int) -> NDArray[np.bool_]:
    """Per step and slot (steps, slots): whether the step's discounted return is (nearly) complete:
    its episode ends in a true termination, or the next cut (a time limit, the collection's end,
    ``cut``) is at least ``horizon`` steps ahead. Returns summed up to a cut miss what PPO adds
    there (the value of the state after it), so the critic is not fitted on the steps before one."""
    steps, slots = terminated.shape
    out = np.empty((steps, slots), dtype=np.bool_)
    to_cut = np.zeros(slots)  # steps to the next cut within the episode (inf: it ends in a termination)
    for t in range(steps - 1, -1, -1):
        to_cut = np.where(cut[t], 0.0, np.where(terminated[t], np.inf, to_cut + 1))
        out[t] = to_cut >= horizon
    return out


def _mean_action(model: Any, obs: Any) -> Any:
    """The policy's deterministic action for a batch of (normalised) observations, differentiable."""
    policy = model.policy
    if hasattr(policy, "get_distribution"):  # PPO / A2C: the Gaussian's mean (before SB3 clips it)
        return policy.get_distribution(obs).distribution.mean
    return model.actor(obs, deterministic=True)  # SAC: the squashed mean


def clone_into(
    model: Any,
    venv: Any,
    teacher: str,
    steps: int,
    *,
    iterations: int | None = None,
    batch_size: int = 4096,
    learning_rate: float = 1e-3,
    discount: float = 0.99,
    seed: int = 0,
    progress: bool = False,
) -> CloneResult:
    """Fit ``model``'s deterministic action to ``teacher``'s on the states the teacher visits.

    The teacher drives ``venv`` (an SB3 VecEnv, possibly a VecNormalize, whose statistics it warms
    up) for ``steps`` vector steps; the policy's mean action is then fitted to the teacher's actions
    by mean squared error (Adam, ``iterations`` minibatches of ``batch_size``; None: 20 passes over
    the samples, at least 100 and at most 1500 minibatches), through the policy's own observation
    preprocessing. A PPO critic is fitted at the same time to the teacher's discounted returns
    (``discount``; the rewards as PPO sees them, through VecNormalize), so that PPO's first
    advantages measure changes from the teacher rather than a random critic's error (an untrained
    critic's first updates undid the cloning in our screens). Only the steps whose return is
    complete enough count for the critic: those whose episode ends in a termination, or at least
    3 / (1 - discount) steps before a time limit or the collection's end (where PPO would add the
    value of the next state, which the teacher's rollout does not know). SAC's actor is fitted to
    the teacher's actions pulled inside its tanh's range (|a| <= 0.999); its critics are left alone.
    ``model.learn`` resets the environment afterwards. ``progress``: a progress bar over the
    teacher's steps and the fit.
    """
    _check_clone_arguments(steps, iterations, batch_size, learning_rate, discount)
    from swarm_env.policies.residual import wrapped_teacher

    act = warm_start_teacher(teacher)
    if wrapped_teacher(venv) == teacher:  # the VecEnv adds the teacher itself: its correction is 0
        act = _zero_actions
    label = f"warm start: {teacher}'s steps" if progress else None
    raw, targets, rewards, terminated, cut = _teacher_rollout(venv, act, steps, label)
    returns = _discounted_returns(venv, rewards, terminated | cut, discount)
    cut[-1] = True  # the collection's end cuts every episode still running
    valid = _far_from_cuts(terminated, cut, math.ceil(3.0 / (1.0 - discount) - 1e-9)).reshape(-1)
    states = venv.normalize_obs(raw) if hasattr(venv, "normalize_obs") else raw  # the final statistics, as PPO sees them
    policy = model.policy
    critic = hasattr(policy, "predict_values") and bool(valid.any())  # PPO: its critic learns the teacher's returns too
    if not hasattr(policy, "get_distribution"):  # SAC's squashed actions cannot reach +-1
        targets = np.clip(targets, -0.999, 0.999)
    if iterations is None:
        iterations = int(np.clip(20 * len(states) // batch_size, 100, 1500))
    mse, value_mse = _fit(model, states, targets, returns.reshape(-1, 1), np.flatnonzero(valid) if critic else None,
                          iterations, batch_size, learning_rate, seed)  # fmt: skip
    return CloneResult(teacher, len(states), int(valid.sum()) if critic else 0, iterations, mse, value_mse)


def _check_clone_arguments(steps: Any, iterations: Any, batch_size: Any, learning_rate: Any, discount: Any) -> None:
    """Raise a ValueError naming the first of :func:`clone_into`'s numeric arguments out of range."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an int >= 1 (vector steps of the teacher), got {steps!r}")
    if iterations is not None and (isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1):
        raise ValueError(f"iterations must be an int >= 1 or None, got {iterations!r}")
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"batch_size must be an int >= 1, got {batch_size!r}")
    bad_rate = isinstance(learning_rate, bool) or not isinstance(learning_rate, int | float)
    if bad_rate or not (math.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"learning_rate must be a finite number > 0, got {learning_rate!r}")
    if isinstance(discount, bool) or not isinstance(discount, int | float) or not 0 < discount < 1:
        raise ValueError(f"discount must be in (0, 1), got {discount!r}")


def _teacher_rollout(venv: Any, act: Callable[[Any], Any], steps: int, bar_label: str | None) -> tuple[Any, ...]:
    """The teacher drives ``venv`` for ``steps`` vector steps: the raw observations (steps * slots,
    obs_dim) and its actions (steps * slots, 2), float32; the raw rewards, the terminations and the
    time-limit cuts, (steps, slots)."""
    obs = venv.reset()
    xs, ys, rewards, terminated, cut = [], [], [], [], []
    bar = None
    if bar_label is not None:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc=bar_label, unit="step")
    for _ in range(steps):
        raw = venv.get_original_obs() if hasattr(venv, "get_original_obs") else obs
        action = np.clip(act(raw), -1.0, 1.0).astype(np.float32)
        xs.append(np.asarray(raw, dtype=np.float32))
        ys.append(action)
        obs, reward, done, infos = venv.step(action)
        rewards.append(venv.get_original_reward() if hasattr(venv, "get_original_reward") else reward)
        limit = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos])
        terminated.append(done & ~limit)
        cut.append(limit)
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    return (np.concatenate(xs), np.concatenate(ys), np.asarray(rewards, dtype=np.float64),
            np.asarray(terminated), np.asarray(cut))  # fmt: skip


def _fit(
    model: Any, states: Any, targets: Any, returns: Any, value_rows: Any, iterations: int, batch_size: int, lr: float, seed: int
) -> tuple[float, float | None]:
    """Adam on the action error (and, on ``value_rows`` unless None, the value error); the errors
    after the fit, on up to 65 536 of the samples."""
    import torch

    x, y = torch.as_tensor(np.asarray(states, dtype=np.float32)), torch.as_tensor(targets)
    v = torch.as_tensor(returns, dtype=torch.float32)
    v_idx = None if value_rows is None else torch.as_tensor(value_rows)
    policy = model.policy
    gen = torch.Generator().manual_seed(int(seed))
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    policy.set_training_mode(True)
    for _ in range(iterations):
        idx = torch.randint(0, len(x), (min(batch_size, len(x)),), generator=gen)
        loss = ((_mean_action(model, x[idx].to(policy.device)) - y[idx]) ** 2).mean()
        if v_idx is not None:
            vb = v_idx[torch.randint(0, len(v_idx), (min(batch_size, len(v_idx)),), generator=gen)]
            loss = loss + ((policy.predict_values(x[vb].to(policy.device)) - v[vb]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.set_training_mode(False)
    with torch.no_grad():
        idx = torch.randperm(len(x), generator=gen)[:65_536]
        mse = float(((_mean_action(model, x[idx].to(policy.device)) - y[idx]) ** 2).mean())
        if v_idx is None:
            return mse, None
        vb = v_idx[torch.randperm(len(v_idx), generator=gen)[:65_536]]
        return mse, float(((policy.predict_values(x[vb].to(policy.device)) - v[vb]) ** 2).mean())
