"""Gymnasium front end: one centralized agent commands the whole swarm, through the CBF safety filter.

:class:`SwarmCBFEnv` is the single env (``gymnasium.make("SwarmCBF-v0")``) and
:class:`SwarmCBFVectorEnv` its vector env (``gymnasium.make_vec("SwarmCBF-v0", num_envs=...)``),
which steps all its sub-envs as one batched :class:`~swarm_env.core.SwarmCore`.
Register both with :func:`swarm_env.registration.register_envs`.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from swarm_env._render_mixin import RenderMixin
from swarm_env.config import SwarmConfig
from swarm_env.core import SwarmCore
from swarm_env.observations import local_observations, obs_bounds, step_with_rewards

__all__ = ["SwarmCBFEnv", "SwarmCBFVectorEnv"]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------- shared by both envs
def _build(config: SwarmConfig | None, gamma: float | None, backend: str, overrides: dict[str, Any]) -> tuple[SwarmConfig, Any]:
    """Resolve the configuration and build the safety filter (None when ``gamma`` is None)."""
    if config is None:
        config = SwarmConfig.paper_case(1)
    if not isinstance(config, SwarmConfig):
        raise TypeError(f"config must be a SwarmConfig or None, got {type(config).__name__}")
    if "max_steps" in overrides:
        raise TypeError(
            "max_steps is the PettingZoo env's episode length; for SwarmCBF-v0 pass max_episode_steps "
            "(gymnasium.make('SwarmCBF-v0', max_episode_steps=...))"
        )
    config = config.replace(**overrides) if overrides else config
    if config.u_max is None:
        raise ValueError("SwarmCBF needs a bounded actuator: actions in [-1, 1] are scaled by config.u_max, got u_max=None")
    if gamma is None:
        return config, None
    from swarm_env.cbf import SafetyFilter  # lazy: only needed with the filter on

    return config, SafetyFilter(config, gamma=gamma, backend=backend)


def _spaces(config: SwarmConfig) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Box]:
    """(observation space, action space) of one env: every robot's local observation, flat."""
    low, high = obs_bounds(config)
    n = config.n_robots
    obs_space = gymnasium.spaces.Box(np.tile(low, n), np.tile(high, n), dtype=np.float32)
    act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2 * n,), dtype=np.float32)
    return obs_space, act_space


def _check_render_mode(render_mode: str | None, modes: list[str]) -> None:
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be one of {modes} or None, got {render_mode!r}")


def _control_step(
    core: SwarmCore, safety_filter: Any, actions: Any, shape: tuple[int, ...]
) -> tuple[Array, Array, dict[str, Array] | None]:
    """Scale, filter and apply ``actions`` (batch, 2N) to every swarm of ``core``.

    Returns the per-swarm reward (mean over robots), the applied input (batch, robots, 2) and the
    filter's per-swarm statistics (None without a filter).
    """
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("action must be finite (got NaN or inf)")
    cfg = core.config
    assert cfg.u_max is not None  # checked in _build
    u_nominal = np.clip(a, -1.0, 1.0).reshape(core.batch_size, core.n_robots, 2) * cfg.u_max
    stats = None
    if safety_filter is None:
        u = u_nominal
    else:
        u, report = safety_filter.filter(core.positions, core.velocities, u_nominal)
        u = np.asarray(u, dtype=np.float64)
        stats = {
            "feasible_fraction": np.asarray(report.feasible, dtype=np.float64).mean(axis=1),
            "fallback_count": np.asarray(report.fallback).sum(axis=1).astype(np.int64),
            "intervention": np.linalg.norm(u - u_nominal, axis=-1).mean(axis=1),
        }
    applied, rewards = step_with_rewards(core, u)
    return rewards.mean(axis=1), applied, stats


def _observations(core: SwarmCore) -> NDArray[np.float32]:
    """Every swarm's observation, robot after robot: (batch, robots * obs_dim) float32."""
    return local_observations(core).reshape(core.batch_size, -1)


class SwarmCBFEnv(RenderMixin, gymnasium.Env[NDArray[np.float32], NDArray[np.float32]]):
    """The paper's robotic swarm as a single-agent Gymnasium env, with the CBF safety filter in the loop.

    ## Description
    One centralized agent commands all N robots of the swarm. The robots move in the plane with
    m x'' + eta x' = u (eq. 1), integrated exactly over the control period T_c = 0.02 s with the
    input held. Every action is a nominal input for all robots; unless ``gamma=None``, it first goes
    through the control barrier function safety filter (:class:`swarm_env.cbf.SafetyFilter`), which
    changes it as little as possible so that no pair of robots comes closer than the safe distance
    r_s, and the filtered input is what the robots receive. The paper's base model (eqs. 2-5) at the
    current state is handed out as ``info["reference_action"]``.

    ## Action Space
    ``Box(-1, 1, (2N,), float32)`` (N = ``n_robots``, 20 by default): entries ``2i, 2i+1`` are robot i's
    force (u_x, u_y) as a fraction of ``u_max`` (200 N by default), so u_i = u_max * action[2i:2i+2]
    newtons. Actions outside [-1, 1] are clipped to it; NaN or inf raises ``ValueError``.
    ``u_max=None`` (an unbounded actuator) is not allowed here and raises ``ValueError``.

    ## Observation Space
    ``Box(low, high, (N D,), float32)``: the local observations of robots 0 ... N-1 (as in the PettingZoo
    env, :func:`swarm_env.observations.local_observations`) concatenated, robot i's at
    ``[D i, D (i+1))``, with D = 4 + 5K + 3 (K = ``n_neighbors``, default 8, so D = 47 and 940 entries):

    | index (robot i)      | meaning                                                   | min        | max       |
    |----------------------|-----------------------------------------------------------|------------|-----------|
    | D i + 0, 1           | own velocity v_x, v_y (m/s)                               | -v_max     | v_max     |
    | D i + 2, 3           | field direction grad c / ‖grad c‖ (0 where grad c = 0)     | -1         | 1         |
    | D i + 4+5k, 5+5k     | k-th nearest neighbour within r_v: x_j - x_i (m)          | -r_v       | r_v       |
    | D i + 6+5k, 7+5k     | its relative velocity v_j - v_i (m/s)                     | -2 v_max   | 2 v_max   |
    | D i + 8+5k           | 1 if slot k holds a neighbour, else 0 (slot all zeros)    | 0          | 1         |
    | D i + 4+5K, 5+5K     | nearest obstacle point relative to the robot (m)          | -s_o       | s_o       |
    | D i + 6+5K           | 1 if an obstacle is within s_o = max(d_o, r_v), else 0    | 0          | 1         |

    v_max = 1.01 u_max / eta (the box-bounded input keeps robots that start at rest below u_max / eta
    per axis), so every bound is finite. With ``normalize_gradient=False`` the field entries are the raw
    gradient and unbounded.

    ## Rewards
    The mean over robots of the per-robot task reward of the PettingZoo env, weights from
    ``config.reward``: ``progress * (velocity along the field direction) - cohesion * mean (‖x_ij‖ - r_c)^2
    - collision * (#robots closer than r_s) - control * (‖u_i‖ / u_max)^2``, computed with the input
    actually applied (after the filter). The mean, not the sum, keeps the scale independent of N.
    See :func:`swarm_env.observations.task_rewards`.

    ## Starting State
    The configured layout (Case 1: a 5 x 4 grid at spacing r_c) centred on the origin, every
    coordinate perturbed uniformly by +-``init_noise`` (0.1 m), all velocities zero.

    ## Episode End
    No termination. Truncation after ``max_episode_steps`` control periods (1500 = 30 s when made by
    ``gymnasium.make("SwarmCBF-v0")``), by the ``TimeLimit`` wrapper, not by the env itself;
    ``config.max_steps`` is not used by this env (it is the PettingZoo env's limit).

    ## Infos
    ``min_distance`` (the swarm's minimum inter-robot distance, m), ``collisions`` (pairs closer than
    r_s), ``reference_action`` (the base model's input at the current state, eq. 14 with the filter
    on, eq. 2 off: float64 (N, 2) in
    newtons, not scaled to the action space), and after a step with the filter on, ``cbf``: a dict with
    ``feasible_fraction`` (fraction of robots whose CBF QP was feasible), ``fallback_count`` (robots
    that used the infeasibility fallback) and ``intervention`` (mean over robots of ‖u_safe - u_nominal‖, N).

    ## Arguments
    ``SwarmCBFEnv(config=None, *, gamma=5.0, backend="exact", render_mode=None, **overrides)``:
    a :class:`swarm_env.SwarmConfig` (default: the paper's Case 1) and any of its fields as keyword
    overrides (a misspelled keyword raises ``TypeError``); ``gamma``, the CBF's class-K gain
    (``None`` turns the filter off); ``backend``, the filter's QP backend; ``render_mode``,
    ``"rgb_array"`` or ``"human"``.

    >>> from swarm_env.gym_env import SwarmCBFEnv
    >>> env = SwarmCBFEnv(gamma=None, n_robots=6, layout="hexagonal")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((282,), (12,))
    >>> action = (info["reference_action"] / env.config.u_max).reshape(-1)
    >>> obs, reward, terminated, truncated, info = env.step(action)

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        config: SwarmConfig | None = None,
        *,
        gamma: float | None = 5.0,
        backend: str = "exact",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.config, self.safety_filter = _build(config, gamma, backend, overrides)
        self.gamma = gamma
        self.backend = backend
        self.render_mode = render_mode
        self.core = SwarmCore(self.config, batch_size=1)
        self.observation_space, self.action_space = _spaces(self.config)  # type: ignore[assignment]
        self._action_shape = (1, 2 * self.config.n_robots)
        self._last_u = np.zeros((1, self.config.n_robots, 2))
        self._renderer: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"SwarmCBFEnv.reset takes no options, got {sorted(options)}")
        self.core.reset(self.np_random)
        self._last_u = np.zeros((1, self.config.n_robots, 2))
        if self.render_mode == "human":
            self.render()
        return _observations(self.core)[0], self._info(None)

    def step(self, action: NDArray[np.float32]) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        reward, self._last_u, stats = _control_step(self.core, self.safety_filter, a[None], self._action_shape)
        if self.render_mode == "human":
            self.render()
        return _observations(self.core)[0], float(reward[0]), False, False, self._info(stats)

    def _reference(self) -> Array:
        """The paper's controller at the current state: eq. (14) behind the CBF (f_O is left to the
        filter's obstacle rows), eq. (2) without it; (batch, robots, 2) newtons."""
        return self.core.base_forces().reference(filtered=self.safety_filter is not None)

    def _info(self, stats: dict[str, Array] | None) -> dict[str, Any]:
        info: dict[str, Any] = {
            "min_distance": float(self.core.min_distance()[0]),
            "collisions": int(self.core.collisions()[0]),
            "reference_action": self._reference()[0].copy(),
        }
        if stats is not None:
            info["cbf"] = {
                "feasible_fraction": float(stats["feasible_fraction"][0]),
                "fallback_count": int(stats["fallback_count"][0]),
                "intervention": float(stats["intervention"][0]),
            }
        return info


class SwarmCBFVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` copies of :class:`SwarmCBFEnv` stepped as one batched :class:`~swarm_env.core.SwarmCore`.

    The vector entry point of ``"SwarmCBF-v0"``: ``gymnasium.make_vec("SwarmCBF-v0", num_envs=8)``.
    Spaces, actions, rewards and infos are those of :class:`SwarmCBFEnv` with a leading
    ``num_envs`` axis; every step runs the filter and the dynamics once for the whole batch.

    Sub-env i is truncated when it has run ``max_episode_steps`` control periods (default 1500;
    ``make_vec`` passes the registered value) and is reset on the *next* call to :meth:`step`
    (``AutoresetMode.NEXT_STEP``, as Gymnasium's own vector envs): that step ignores its action and
    returns its new first observation, reward 0, ``terminated = truncated = False`` and its reset
    info (without ``cbf``: ``info["_cbf"][i]`` is False). Infos are batched the way
    ``SyncVectorEnv`` batches them: ``info[key]`` is an array over sub-envs and ``info["_" + key]`` the
    mask of sub-envs that report it.

    ``render()`` returns a tuple of ``num_envs`` RGB frames (``render_mode="rgb_array"`` only).

    >>> import numpy as np
    >>> from swarm_env.gym_env import SwarmCBFVectorEnv
    >>> envs = SwarmCBFVectorEnv(num_envs=4, gamma=None, max_episode_steps=100, n_robots=6)
    >>> obs, infos = envs.reset(seed=0)
    >>> obs.shape, infos["reference_action"].shape
    ((4, 282), (4, 6, 2))
    >>> obs, rewards, terminations, truncations, infos = envs.step(np.zeros((4, 12), dtype=np.float32))
    >>> rewards.shape
    (4,)
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: SwarmConfig | None = None,
        *,
        max_episode_steps: int = 1500,
        gamma: float | None = 5.0,
        backend: str = "exact",
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        for name, value in (("num_envs", num_envs), ("max_episode_steps", max_episode_steps)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.config, self.safety_filter = _build(config, gamma, backend, overrides)
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.gamma = gamma
        self.backend = backend
        self.render_mode = render_mode
        self.core = SwarmCore(self.config, batch_size=self.num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._action_shape = (self.num_envs, 2 * self.config.n_robots)
        self._prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        self._last_u = np.zeros((self.num_envs, self.config.n_robots, 2))
        self._renderer: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"SwarmCBFVectorEnv.reset takes no options, got {sorted(options)}")
        self.core.reset(self.np_random)
        self._prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        self._last_u = np.zeros((self.num_envs, self.config.n_robots, 2))
        return _observations(self.core), self._infos(None, np.zeros(self.num_envs, dtype=np.bool_))

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        rewards, self._last_u, stats = _control_step(self.core, self.safety_filter, actions, self._action_shape)
        terminations = np.zeros(self.num_envs, dtype=np.bool_)
        truncations = self.core.steps >= self.max_episode_steps
        reset = self._prev_done
        if reset.any():  # NEXT_STEP autoreset of the sub-envs that ended on the previous step
            self.core.reset(self.np_random, np.flatnonzero(reset))
            rewards[reset] = 0.0
            truncations[reset] = False
            self._last_u[reset] = 0.0
        self._prev_done = terminations | truncations
        return _observations(self.core), rewards, terminations, truncations, self._infos(stats, reset)

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' "
                '(e.g. gymnasium.make_vec("SwarmCBF-v0", render_mode="rgb_array"))'
            )
            return None
        if self._renderer is None:
            from swarm_env.rendering import SwarmRenderer

            self._renderer = SwarmRenderer(self.config, human=False)
        return tuple(self._renderer.draw(self.core, i, u=self._last_u[i]) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _reference(self) -> Array:
        """The paper's controller at the current state: eq. (14) behind the CBF (f_O is left to the
        filter's obstacle rows), eq. (2) without it; (batch, robots, 2) newtons."""
        return self.core.base_forces().reference(filtered=self.safety_filter is not None)

    def _infos(self, stats: dict[str, Array] | None, reset: NDArray[np.bool_]) -> dict[str, Any]:
        """Batched infos with ``SyncVectorEnv``'s masks; ``cbf`` only for the sub-envs that were stepped."""
        everyone = np.ones(self.num_envs, dtype=np.bool_)
        infos: dict[str, Any] = {
            "min_distance": self.core.min_distance(),
            "_min_distance": everyone,
            "collisions": self.core.collisions().astype(np.int64),
            "_collisions": everyone.copy(),
            "reference_action": self._reference().copy(),
            "_reference_action": everyone.copy(),
        }
        if stats is not None:
            stepped = ~reset
            cbf: dict[str, Any] = {}
            for key, value in stats.items():
                cbf[key] = np.where(stepped, value, 0).astype(value.dtype)
                cbf["_" + key] = stepped.copy()
            infos["cbf"], infos["_cbf"] = cbf, stepped.copy()
        return infos
