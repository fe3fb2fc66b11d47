"""The one rollout loop: controllers acting on a batched pipeline, step after step.

:func:`rollout` is the loop under the frequency sweep (:func:`swarm_env.evaluation.simulate`), the
episode evaluation (:func:`swarm_env.evaluation.episodes.evaluate`) and the safety runs
(:func:`swarm_env.evaluation.safety.safety_run`). It asks ``act`` for the batch's actions, steps
the pipeline (:meth:`~swarm_env.pipeline.SwarmPipeline.advance` for the physics alone, or
:meth:`~swarm_env.pipeline.SwarmPipeline.step` with observations, rewards and infos) and hands each
:class:`StepRecord` to ``on_step``. :func:`controller_actions` builds ``act`` for a batch whose
swarms run different controllers (each policy called once per step on its own swarms), and
:class:`EpisodeStats` sums what an episode did, per swarm (also the SB3 VecEnv's training log).

>>> import numpy as np
>>> from swarm_env.pipeline import SwarmPipeline
>>> from swarm_env.policies import Controller
>>> pipe = SwarmPipeline(batch_size=2, gamma=5.0, residual=True)
>>> obs, infos = pipe.reset(seed=0)
>>> act = controller_actions([Controller("base"), Controller("base")], pipe.n_robots)
>>> rollout(pipe, act, 10, observe=act.needs_observations)
10
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EPISODE_KEYS", "EpisodeStats", "StepRecord", "controller_actions", "rollout"]

#: What an episode summary holds.
EPISODE_KEYS = ("return", "length", "success", "fragmented", "collisions", "min_distance", "interventions")


class EpisodeStats:
    """Accumulates, per swarm of a batch, what one episode did.

    * ``return``: sum over steps of the mean reward over robots;
    * ``length``: steps; ``success`` and ``fragmented``: the task's values at the last step
      (NaN / False if the task reports none);
    * ``collisions``: robot-pair-steps closer than r_s; ``min_distance``: the smallest inter-robot
      distance of the episode;
    * ``interventions``: the fraction of robot-steps whose input the safety filter changed
      (||u_safe - u_nominal|| > 1e-9 action units).
    """

    def __init__(self, batch_size: int) -> None:
        self.batch_size = batch_size
        self._ret = np.zeros(batch_size)
        self._len = np.zeros(batch_size, dtype=np.int64)
        self._coll = np.zeros(batch_size, dtype=np.int64)
        self._mind = np.full(batch_size, np.inf)
        self._inter = np.zeros(batch_size)
        self._success = np.full(batch_size, np.nan)
        self._frag = np.zeros(batch_size, dtype=bool)

    def reset(self, mask: NDArray[np.bool_] | None = None, min_distance: NDArray[np.float64] | None = None) -> None:
        """Start new episodes for the swarms in ``mask`` (all by default), at distances ``min_distance``."""
        m = np.ones(self.batch_size, dtype=bool) if mask is None else mask
        self._ret[m] = 0.0
        self._len[m] = 0
        self._coll[m] = 0
        self._mind[m] = np.inf if min_distance is None else min_distance[m]
        self._inter[m] = 0.0
        self._success[m] = np.nan
        self._frag[m] = False

    def update(self, rewards: NDArray[np.float64], infos: Any, active: NDArray[np.bool_] | None = None) -> None:
        """Add one step (``rewards`` (batch, robots), the pipeline's ``BatchInfo``) for the ``active`` swarms."""
        a = np.ones(self.batch_size, dtype=bool) if active is None else active
        sw = infos.swarm
        self._ret[a] += rewards.mean(axis=1)[a]
        self._len[a] += 1
        self._coll[a] += sw["collisions"][a]
        self._mind[a] = np.minimum(self._mind[a], sw["min_distance"][a])
        if "cbf" in infos.robot:
            changed = infos.robot["cbf"]["intervention"] > 1e-9
            self._inter[a] += changed.mean(axis=1)[a]
        if "success" in sw:
            self._success[a] = sw["success"][a]
        if "fragmented" in sw:
            self._frag[a] = sw["fragmented"][a]

    def summary(self, b: int) -> dict[str, float]:
        """Swarm b's episode so far."""
        n = max(int(self._len[b]), 1)
        return {
            "return": float(self._ret[b]),
            "length": int(self._len[b]),
            "success": float(self._success[b]),
            "fragmented": bool(self._frag[b]),
            "collisions": int(self._coll[b]),
            "min_distance": float(self._mind[b]),
            "interventions": float(self._inter[b] / n),
        }


@dataclass
class StepRecord:
    """What step ``k`` of a rollout did (``k`` = 0 is the first step).

    ``transition`` is the pipeline's :class:`~swarm_env.tasks.Transition`; with ``rewards=True`` the
    step's ``rewards`` (batch, robots), ``terminated``, ``truncated`` and ``infos`` are set too, and
    ``active`` marks the swarms whose episode was still running when the step began.
    """

    k: int
    transition: Any
    rewards: NDArray[np.float64] | None = None
    terminated: NDArray[np.bool_] | None = None
    truncated: NDArray[np.bool_] | None = None
    infos: Any = None
    active: NDArray[np.bool_] | None = None


def rollout(
    pipe: Any,
    act: Callable[[NDArray[np.float32] | None], NDArray[np.float64]],
    steps: int,
    *,
    rewards: bool = False,
    observe: bool = False,
    obs: NDArray[np.float32] | None = None,
    on_step: Callable[[StepRecord], None] | None = None,
    until_done: bool = False,
) -> int:
    """Step ``pipe`` ``steps`` times with ``act(obs)``'s actions; return the number of steps taken.

    ``observe``: ``act`` gets the observation of the current state (else None). ``rewards``: step
    with :meth:`~swarm_env.pipeline.SwarmPipeline.step` (observations, rewards, infos; the
    observation it returns is the next ``act``'s), else with ``advance`` (physics only). ``obs``: the
    observation of the start state, if the caller has it (from ``reset``). ``until_done`` (with
    ``rewards``): stop once every swarm's episode has ended.
    """
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 0:
        raise ValueError(f"steps must be an int >= 0, got {steps!r}")
    if until_done and not rewards:
        raise ValueError("until_done needs rewards=True (episodes end in step(), not in advance())")
    observe = observe or bool(getattr(act, "needs_observations", False))  # controller_actions says what it needs
    active = np.ones(pipe.batch_size, dtype=np.bool_)
    for k in range(int(steps)):
        if observe and obs is None:
            obs = pipe.observe()
        actions = act(obs if observe else None)
        if rewards:
            was_active = active.copy()
            obs, r, term, trunc, infos = pipe.step(actions)
            active &= ~(term | trunc)
            record = StepRecord(k, pipe.last_transition, r, term, trunc, infos, was_active)
        else:
            record = StepRecord(k, pipe.advance(actions))
            obs = None
        if on_step is not None:
            on_step(record)
        if until_done and not active.any():
            return k + 1
    return int(steps)


class controller_actions:
    """``act`` for :func:`rollout` when swarm k of the batch runs ``controllers[k]``.

    Base-model controllers (``policy == "base"``) act with zeros: their swarms run the pipeline in
    residual mode, where zero is the base model itself (eq. 14 behind the filter, eq. 2 without).
    Every other policy is called once per step on the observations of all its swarms (grouped by
    policy object), and its actions are checked for shape. ``needs_observations`` says whether any
    controller reads observations.
    """

    def __init__(self, controllers: Sequence[Any], n_robots: int) -> None:
        self.n_robots = int(n_robots)
        self.groups: dict[int, tuple[Any, list[int]]] = {}
        for k, c in enumerate(controllers):
            if c.policy != "base":
                self.groups.setdefault(id(c.policy), (c.policy, []))[1].append(k)
        self.actions = np.zeros((len(controllers), self.n_robots, 2))
        self.needs_observations = bool(self.groups)
        for policy, _ in self.groups.values():
            if hasattr(policy, "reset") and callable(policy.reset):
                policy.reset()  # e.g. RandomPolicy: the same draws in every rollout

    def __call__(self, obs: NDArray[np.float32] | None) -> NDArray[np.float64]:
        for policy, idx in self.groups.values():
            assert obs is not None
            a = np.asarray(policy(obs[idx]), dtype=np.float64)
            if a.shape != (len(idx), self.n_robots, 2):
                raise ValueError(
                    f"policy {policy!r} returned actions of shape {a.shape}; expected (swarms, robots, 2) = "
                    f"{(len(idx), self.n_robots, 2)}"
                )
            self.actions[idx] = a
        return self.actions
