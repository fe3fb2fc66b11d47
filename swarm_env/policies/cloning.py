"""Behaviour cloning of a hand-written controller into a stable-baselines3 policy: the warm start of
``swarm-env train --warm-start``.

Why a warm start. On the gap task the success of "base model + a push along the field" is not
monotone in the push: the base model passes about a fifth of the robots without tearing, a push of
half an action unit tears the swarm in most episodes, a full unit (``field+base``) passes most
robots at gamma 5 (docs/rl.md). A policy that starts at the base model (a residual of 0) and
follows the policy gradient meets that valley first and stays before it. Cloning ``field+base``
first starts PPO beyond it; PPO then has to keep the swarm connected at every gamma, which the
teacher does not. The learned policy is compared with its teacher in every evaluation.

Written by hand: SB3 has no behaviour-cloning step (the ``imitation`` package does, but pins its
own SB3 and gymnasium ranges and trains through a separate policy object); the fit is a few lines
of supervised learning on the policy's own mean action.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["WARM_STARTS", "CloneResult", "clone_into", "warm_start_teacher"]

#: Teachers of the warm start, by name (the evaluation's hand-written baselines).
WARM_STARTS = ("field",)


@dataclass(frozen=True)
class CloneResult:
    """What the warm start did: the teacher, the samples it fitted, the final mean squared errors of
    the actions and (PPO) of the values."""

    teacher: str
    samples: int
    iterations: int
    mse: float
    value_mse: float

    def as_dict(self) -> dict[str, Any]:
        return {f: getattr(self, f) for f in ("teacher", "samples", "iterations", "mse", "value_mse")}


def warm_start_teacher(name: str) -> Callable[[NDArray[np.float32]], NDArray[np.float64]]:
    """The teacher of ``name`` as a function of raw observations (..., obs_dim) to actions (..., 2).

    ``"field"``: one action unit along the observed field direction (entries 2, 3), the evaluation's
    ``field`` baseline; in residual mode (the default of the training) the robots then run the
    ``field+base`` baseline.
    """
    from swarm_env.policies.base import FieldPolicy

    if name not in WARM_STARTS:
        raise ValueError(f"warm_start must be one of {list(WARM_STARTS)} or None, got {name!r}")
    return FieldPolicy()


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
    the samples, at least 100 and at most 1500 minibatches), through the policy's
    own observation preprocessing. A PPO critic is fitted at the same time to the teacher's
    discounted returns (``discount``; the rewards as PPO sees them, through VecNormalize), so that
    PPO's first advantages measure changes from the teacher rather than a random critic's error: an
    untrained critic's first updates undo the cloning. ``model.learn`` resets the environment
    afterwards. ``progress``: a progress bar over the teacher's steps and the fit.
    """
    import torch

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an int >= 1 (vector steps of the teacher), got {steps!r}")
    act = warm_start_teacher(teacher)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc=f"warm start: {teacher} (teacher's steps, then the fit)", unit="step")
    obs = venv.reset()
    xs, ys, rewards, dones = [], [], [], []
    for _ in range(steps):
        if bar is not None:
            bar.update()
        raw = venv.get_original_obs() if hasattr(venv, "get_original_obs") else obs
        action = np.clip(act(raw), -1.0, 1.0).astype(np.float32)
        xs.append(np.asarray(raw, dtype=np.float32))
        ys.append(action)
        obs, reward, done, _ = venv.step(action)
        rewards.append(venv.get_original_reward() if hasattr(venv, "get_original_reward") else reward)
        dones.append(done)
    returns = _discounted_returns(venv, np.asarray(rewards, dtype=np.float64), np.asarray(dones), discount)
    states = np.concatenate(xs)
    if hasattr(venv, "normalize_obs"):  # through the statistics as they stand at the end, as PPO will see them
        states = venv.normalize_obs(states)
    x, y = torch.as_tensor(np.asarray(states, dtype=np.float32)), torch.as_tensor(np.concatenate(ys))
    v = torch.as_tensor(returns.reshape(-1, 1), dtype=torch.float32)
    if iterations is None:
        iterations = int(np.clip(20 * len(x) // batch_size, 100, 1500))
    gen = torch.Generator().manual_seed(int(seed))
    policy = model.policy
    opt = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    loss = value_loss = torch.zeros(())
    policy.set_training_mode(True)
    for _ in range(iterations):
        idx = torch.randint(0, len(x), (min(batch_size, len(x)),), generator=gen)
        xb = x[idx].to(policy.device)
        loss = ((_mean_action(model, xb) - y[idx]) ** 2).mean()
        total = loss
        if hasattr(policy, "predict_values"):  # PPO: its critic learns the teacher's returns too
            value_loss = ((policy.predict_values(xb) - v[idx]) ** 2).mean()
            total = loss + value_loss
        opt.zero_grad()
        total.backward()
        opt.step()
    policy.set_training_mode(False)
    if bar is not None:
        bar.close()
    return CloneResult(teacher, int(len(x)), int(iterations), float(loss.detach()), float(value_loss.detach()))
