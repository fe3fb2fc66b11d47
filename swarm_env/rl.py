"""RL training behind the CBF filter: a stable-baselines3 VecEnv whose slots are robots.

One policy is shared by all robots (the swarm is anonymous and decentralized): every slot of the
VecEnv is one robot of one swarm of a single batched :class:`~swarm_env.core.SwarmCore`, observing its
local observation and acting with its own input. ``num_swarms`` swarms of N robots give
``num_envs = num_swarms * N`` slots, stepped as one batched simulation (no per-env Python loop), so a
PPO rollout of 64 swarms of 20 robots collects 1280 transitions per step.

Episodes end per swarm by truncation after ``max_episode_steps``: all robots of that swarm report
``done`` with ``infos[i]["TimeLimit.truncated"] = True`` and ``infos[i]["terminal_observation"]``, and
the swarm is reset in place (the SB3 auto-reset contract). It is written by hand instead of using
SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``: those never set
``TimeLimit.truncated`` (so SB3 does not bootstrap truncated episodes), their ``ConcatVecEnv`` has no
``seed`` (``PPO(..., seed=0)`` fails), and they step each swarm as its own env instead of one batch.

Requires the ``rl`` extra: ``pip install -c constraints.txt "swarm-env[rl]"``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - optional extra
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled('swarm_env.rl needs stable-baselines3: pip install -c constraints.txt "swarm-env[rl]"') from exc

from swarm_env.config import SwarmConfig
from swarm_env.control import ControlSpec
from swarm_env.frontend import FrontEnd, build_pipeline
from swarm_env.rollout import EpisodeStats

__all__ = ["RobotSlotVecEnv", "SwarmSlotVecEnv"]


class RobotSlotVecEnv(FrontEnd, VecEnv):
    """SB3 ``VecEnv``: slot k is robot ``k % N`` of swarm ``k // N``; one shared policy for all robots.

    A thin adapter over :class:`~swarm_env.pipeline.SwarmPipeline` (the same action map, filter,
    step and task as every other front end).

    Args:
        num_swarms: swarms simulated together (>= 1).
        config: :class:`~swarm_env.SwarmConfig` (default: the paper's Case 1).
        task: a task name or :class:`~swarm_env.tasks.Task` (default: chosen from the config's field).
        max_episode_steps: control periods per episode (truncation).
        control: a :class:`~swarm_env.control.ControlSpec`, or its fields as keywords, the same in every
            front end: ``gamma`` (default 5.0; ``None``: no filter), ``condition`` ("sampled" or "paper"),
            ``backend``, ``action_scale``, ``residual``, ``intervention_penalty`` (subtracted times
            ||u_safe - u_nom|| / action_scale from each robot's reward), ``filter_options``.
        **kwargs: the control fields above, and SwarmConfig fields (a misspelled one raises TypeError).

    Observation: one robot's task observation (see :class:`swarm_env.tasks.FieldTask`). Action:
    ``Box(-1, 1, (2,))``, the pipeline's action convention. Reward: the robot's task reward. Infos
    (per slot, describing the state of the returned observation, i.e. after an auto-reset the new
    episode's): ``reference_action`` (the base model in action units, eq. 14 behind the filter: an
    imitation target), ``min_distance``, ``collisions`` and ``time`` of the robot's swarm,
    ``applied_force`` (N), ``cost`` (the robot's safety cost, :func:`swarm_env.infos.robot_cost`) and
    ``cbf_fallback`` (the robot's QP was infeasible) of the step, the
    task's step info (for a done slot: its terminal step's, as SB3 expects), and for a done slot
    ``swarm_episode``: the swarm's episode summary (:class:`swarm_env.rollout.EpisodeStats`:
    return, length, success, fragmented, collisions, min_distance, interventions, and its gamma).

    Example:
        >>> from swarm_env.rl import RobotSlotVecEnv
        >>> env = RobotSlotVecEnv(num_swarms=2, gamma=5.0, max_episode_steps=50)
        >>> env.num_envs, env.observation_space.shape
        (40, (47,))
        >>> seeds = env.seed(0)
        >>> obs = env.reset()
        >>> obs, rewards, dones, infos = env.step(env.reference_actions())
    """

    render_mode: str | None = None  # no rendering of a batch of slots; SB3 reads it through get_attr
    _robot_slots = True  # SwarmSlotVecEnv: one slot per swarm

    def __init__(
        self,
        num_swarms: int = 8,
        config: SwarmConfig | int | None = None,
        *,
        task: Any = None,
        max_episode_steps: int = 1500,
        control: ControlSpec | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(num_swarms, bool) or not isinstance(num_swarms, int | np.integer) or num_swarms < 1:
            raise ValueError(f"num_swarms must be an int >= 1, got {num_swarms!r}")
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int | np.integer) or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
        self.pipeline = build_pipeline(
            type(self).__name__,
            config,
            task,
            kwargs,
            batch_size=int(num_swarms),
            max_episode_steps=int(max_episode_steps),
            control=control,
            defaults={"gamma": 5.0},
        )
        self.config = self.pipeline.config
        self.num_swarms = int(num_swarms)
        self.n_robots = self.config.n_robots
        self.max_episode_steps = int(max_episode_steps)
        low, high = self.pipeline.observation_bounds()
        if self._robot_slots:
            obs_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
            act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
            self._per_slot = self.n_robots  # slots per swarm
        else:  # SwarmCBF-v0's spaces: every robot's observation and action, flat
            n = self.n_robots
            obs_space = gymnasium.spaces.Box(np.tile(low, n), np.tile(high, n), dtype=np.float32)
            act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2 * n,), dtype=np.float32)
            self._per_slot = 1
        super().__init__(self.num_swarms * self._per_slot, obs_space, act_space)
        self._actions: NDArray[np.float64] | None = None
        self._reference: NDArray[np.float64] | None = None
        self.episodes = EpisodeStats(self.num_swarms)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> NDArray[np.float32]:
        seed = self._seeds[0]
        self._reset_seeds()
        obs, infos = self.pipeline.reset(seed=seed)
        self.episodes.reset(None, infos.swarm["min_distance"])
        self.reset_infos = self._slot_infos(infos)
        self._actions = self._reference = None  # nothing set before a reset answers the new episodes
        return obs.reshape(self.num_envs, -1)

    def _slot_actions(self, actions: NDArray, what: str) -> NDArray[np.float64]:
        a = np.asarray(actions, dtype=np.float64)
        shape = (self.num_envs, *tuple(self.action_space.shape or ()))
        if a.shape != shape:
            raise ValueError(f"{what} must have shape {shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{what} must be finite (got NaN or inf)")
        return a

    def step_async(self, actions: NDArray) -> None:
        self._actions = self._slot_actions(actions, "actions")

    def set_penalty_reference(self, actions: NDArray) -> None:
        """Actions (shaped as :meth:`step_async`'s) whose filter change the next step's intervention
        penalty does not count: it counts only the change beyond it (``SwarmPipeline.step``'s
        ``penalty_reference``; ``TrainConfig.penalty_beyond_teacher`` passes the controller the policy corrects)."""
        self._reference = self._slot_actions(actions, "penalty reference actions")

    def step_wait(self) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        actions = self._actions.reshape(self.num_swarms, self.n_robots, 2)
        reference = None if self._reference is None else self._reference.reshape(self.num_swarms, self.n_robots, 2)
        self._actions = self._reference = None
        obs, rewards, terminated, truncated, infos = self.pipeline.step(actions, penalty_reference=reference)
        self.episodes.update(rewards, infos)
        done_swarm = terminated | truncated
        gamma = self.pipeline.gamma  # the finished episodes' (a gamma range draws anew at the reset below)
        finished = {int(b): {**self.episodes.summary(int(b)), "gamma": float(gamma[b])} for b in np.flatnonzero(done_swarm)}
        obs = obs.reshape(self.num_envs, -1)
        rewards = rewards if self._robot_slots else rewards.mean(axis=1, keepdims=True)
        terminal_obs = obs.copy() if done_swarm.any() else None
        if done_swarm.any():  # SB3 auto-reset: the new episode's observation *and* state infos
            new_obs, fresh = self.pipeline.reset(indices=np.flatnonzero(done_swarm))
            obs = new_obs.reshape(self.num_envs, -1)
            infos.take_from(fresh, done_swarm)
            self.episodes.reset(done_swarm, fresh.swarm["min_distance"])
        slot_infos = self._slot_infos(infos)
        dones = np.repeat(done_swarm, self._per_slot)
        if terminal_obs is not None:
            trunc = np.repeat(truncated & ~terminated, self._per_slot)
            for k in np.flatnonzero(dones):
                slot_infos[k]["terminal_observation"] = terminal_obs[k]
                slot_infos[k]["TimeLimit.truncated"] = bool(trunc[k])
                slot_infos[k]["swarm_episode"] = finished[k // self._per_slot]
        return obs, rewards.reshape(-1).astype(np.float32), dones, slot_infos

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [getattr(self, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    # ------------------------------------------------------------------ helpers
    def reference_actions(self) -> NDArray[np.float64]:
        """The base model's input for every slot in action units (eq. 14 behind the filter), (num_envs, *action shape)."""
        return self.pipeline.reference_actions().reshape(self.num_envs, -1)

    def state(self) -> NDArray[np.float64]:
        """Positions and velocities of every swarm, (num_swarms, robots, 4)."""
        return self.pipeline.state()

    def _slot_infos(self, infos: Any) -> list[dict[str, Any]]:
        if not self._robot_slots:
            out = infos.swarm_views()
            for info in out:
                info["reference_action"] = info["reference_action"].reshape(-1)
            return out
        return infos.robot_slots({"fallback": "cbf_fallback"})

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return list(indices)


class SwarmSlotVecEnv(RobotSlotVecEnv):
    """SB3 ``VecEnv`` of ``SwarmCBF-v0``: one slot per swarm, the centralized policy commanding all robots.

    This is the SB3 route to the batched ``SwarmCBF-v0`` vector env. SB3 cannot train on a
    Gymnasium 1.x ``VectorEnv`` directly (its ``VecEnv`` contract resets a finished env inside
    ``step`` and returns ``terminal_observation`` in a list of per-env infos, where Gymnasium's
    vector envs reset on the next step and batch infos in one dict), so this class is the same
    batched pipeline with SB3's contract: observation ``(N * obs_dim,)``, action ``(2N,)`` in [-1, 1]
    (times ``action_scale``), reward the mean over robots, infos as ``SwarmCBF-v0``'s ``info``.
    Arguments as :class:`RobotSlotVecEnv`.

    >>> from swarm_env.rl import SwarmSlotVecEnv
    >>> env = SwarmSlotVecEnv(num_swarms=3, max_episode_steps=50)
    >>> env.num_envs, env.observation_space.shape, env.action_space.shape
    (3, (940,), (40,))
    """

    _robot_slots = False
