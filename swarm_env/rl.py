"""RL training behind the CBF filter: a stable-baselines3 VecEnv whose slots are robots.

One policy is shared by all robots (the swarm is anonymous and decentralized): every slot of the
VecEnv is one robot of one swarm of a single batched :class:`~swarm_env.core.SwarmCore`, observing its
local observation and acting with its own input. ``num_swarms`` swarms of N robots give
``num_envs = num_swarms * N`` slots, stepped as one batched simulation (no per-env Python loop), so a
PPO rollout of 64 swarms of 20 robots collects 1280 transitions per step.

Episodes end per swarm by truncation after ``max_episode_steps``: all robots of that swarm report
``done`` with ``infos[i]["TimeLimit.truncated"] = True`` and ``infos[i]["terminal_observation"]``, and
the swarm is reset in place (the SB3 auto-reset contract; SuperSuit's wrappers get both wrong, see
NOTES.md, which is why this is written by hand instead of ``pettingzoo_env_to_vec_env_v1``).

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
from swarm_env.core import SwarmCore
from swarm_env.observations import local_observations, obs_bounds, step_with_rewards

__all__ = ["RobotSlotVecEnv"]


class RobotSlotVecEnv(VecEnv):
    """SB3 ``VecEnv``: slot k is robot ``k % N`` of swarm ``k // N``; one shared policy for all robots.

    Args:
        num_swarms: swarms simulated together (>= 1).
        config: :class:`~swarm_env.SwarmConfig` (default: the paper's Case 1); ``u_max`` must be set.
        gamma: CBF parameter of the safety filter every action goes through (``None``: no filter).
        backend: CBF backend ("exact" or "cvxpy").
        max_episode_steps: control periods per episode (truncation).
        intervention_penalty: subtract ``intervention_penalty * ||u_safe - u_nom|| / u_max`` from each
            robot's reward (teaches the policy to need the filter less; 0 by default).
        **overrides: SwarmConfig fields (a misspelled one raises TypeError).

    Observation: one robot's local observation (see :class:`swarm_env.SwarmParallelEnv`). Action:
    ``Box(-1, 1, (2,))``, times ``u_max`` newtons, then filtered. Reward: the robot's task reward
    (:func:`swarm_env.observations.task_rewards`). Infos: ``min_distance`` and ``collisions`` of the
    robot's swarm, ``cbf_fallback`` (the robot's QP was infeasible), ``reference_action`` (the base
    model's input, eq. 14 behind the filter, as a fraction of u_max: an imitation target).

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

    def __init__(
        self,
        num_swarms: int = 8,
        config: SwarmConfig | None = None,
        *,
        gamma: float | None = 5.0,
        backend: str = "exact",
        max_episode_steps: int = 1500,
        intervention_penalty: float = 0.0,
        **overrides: Any,
    ) -> None:
        if isinstance(num_swarms, bool) or not isinstance(num_swarms, int | np.integer) or num_swarms < 1:
            raise ValueError(f"num_swarms must be an int >= 1, got {num_swarms!r}")
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int | np.integer) or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
        if not (np.isfinite(intervention_penalty) and intervention_penalty >= 0):
            raise ValueError(f"intervention_penalty must be >= 0, got {intervention_penalty!r}")
        config = SwarmConfig.paper_case(1) if config is None else config
        if not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig or None, got {type(config).__name__}")
        self.config = config.replace(**overrides) if overrides else config
        if self.config.u_max is None:
            raise ValueError("RobotSlotVecEnv scales actions in [-1, 1] by config.u_max: set u_max (got None)")
        self.core = SwarmCore(self.config, batch_size=int(num_swarms))
        self.safety_filter = None
        if gamma is not None:
            from swarm_env.cbf import SafetyFilter

            self.safety_filter = SafetyFilter(self.config, gamma=gamma, backend=backend)
        self.num_swarms = int(num_swarms)
        self.n_robots = self.config.n_robots
        self.max_episode_steps = int(max_episode_steps)
        self.intervention_penalty = float(intervention_penalty)
        low, high = obs_bounds(self.config)
        obs_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        super().__init__(self.num_swarms * self.n_robots, obs_space, act_space)
        self._actions: NDArray[np.float64] | None = None
        self._rng = np.random.default_rng()
        self._fallback = np.zeros((self.num_swarms, self.n_robots), dtype=bool)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> NDArray[np.float32]:
        seed = self._seeds[0]
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._reset_seeds()
        self.core.reset(self._rng)
        self._fallback[:] = False
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._obs()

    def step_async(self, actions: NDArray) -> None:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite (got NaN or inf)")
        self._actions = a

    def step_wait(self) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        core, cfg = self.core, self.config
        u_max = float(cfg.u_max)  # type: ignore[arg-type]  # checked in __init__
        u_nom = np.clip(self._actions, -1.0, 1.0).reshape(self.num_swarms, self.n_robots, 2) * u_max
        self._actions = None
        u = u_nom
        if self.safety_filter is not None:
            u, report = self.safety_filter.filter(core.positions, core.velocities, u_nom)
            self._fallback = report.fallback
        applied, rewards = step_with_rewards(core, u)
        if self.intervention_penalty:
            rewards -= self.intervention_penalty * np.linalg.norm(applied - u_nom, axis=-1) / u_max
        obs = self._obs()
        done_swarm = core.steps >= self.max_episode_steps
        dones = np.repeat(done_swarm, self.n_robots)
        infos = self._infos()
        if done_swarm.any():
            idx = np.flatnonzero(done_swarm)
            for k in np.flatnonzero(dones):
                infos[k]["terminal_observation"] = obs[k].copy()
                infos[k]["TimeLimit.truncated"] = True
            core.reset(self._rng, idx)
            obs = self._obs()
        return obs, rewards.reshape(-1).astype(np.float32), dones, infos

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
    def reference_actions(self) -> NDArray[np.float32]:
        """The base model's input for every slot as a fraction of u_max (eq. 14 behind the filter)."""
        u = self.core.base_forces().reference(filtered=self.safety_filter is not None)
        return np.clip(u.reshape(-1, 2) / float(self.config.u_max), -1, 1).astype(np.float32)  # type: ignore[arg-type]

    def _obs(self) -> NDArray[np.float32]:
        return local_observations(self.core).reshape(self.num_envs, -1)

    def _infos(self) -> list[dict[str, Any]]:
        md = self.core.min_distance()
        coll = self.core.collisions()
        ref = self.reference_actions()
        fb = self._fallback.reshape(-1)
        n = self.n_robots
        return [
            {
                "min_distance": float(md[k // n]),
                "collisions": int(coll[k // n]),
                "cbf_fallback": bool(fb[k]),
                "reference_action": ref[k],
            }
            for k in range(self.num_envs)
        ]

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int | np.integer):
            return [int(indices)]
        return list(indices)
