"""Gymnasium front end: one centralized agent commands the whole swarm, through the CBF safety filter.

:class:`SwarmCBFEnv` is the single env (``gymnasium.make("SwarmCBF-v0")``) and
:class:`SwarmCBFVectorEnv` its vector env (``gymnasium.make_vec("SwarmCBF-v0", num_envs=...)``),
which steps all its sub-envs as one batched :class:`~swarm_env.pipeline.SwarmPipeline` (the same
control pipeline as every other front end).
Register both with :func:`swarm_env.registration.register_envs`.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium
import numpy as np
from gymnasium.utils import EzPickle
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from swarm_env._render_mixin import RenderMixin, draw_swarm, real_time_metadata
from swarm_env.config import SwarmConfig
from swarm_env.control import ControlSpec
from swarm_env.frontend import FrontEnd, build_pipeline
from swarm_env.pipeline import STATE_KEYS, SwarmPipeline

__all__ = ["SwarmCBFEnv", "SwarmCBFVectorEnv"]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------- shared by both envs
def _pipeline(
    owner: str, config: SwarmConfig | int | None, task: Any, control: Any, kwargs: dict[str, Any], **build: Any
) -> SwarmPipeline:
    """The pipeline of a SwarmCBF env: filtered by default (gamma 5), ``max_steps`` refused."""
    if "max_steps" in kwargs:
        raise TypeError(
            "max_steps is a SwarmConfig field that this env does not use; for SwarmCBF-v0 pass max_episode_steps "
            "(gymnasium.make('SwarmCBF-v0', max_episode_steps=...))"
        )
    return build_pipeline(owner, config, task, kwargs, control=control, defaults={"gamma": 5.0}, **build)


def _spaces(pipeline: SwarmPipeline) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Box]:
    """(observation space, action space) of one env: every robot's observation, flat; every robot's action, flat."""
    low, high = pipeline.observation_bounds()
    n = pipeline.n_robots
    obs_space = gymnasium.spaces.Box(np.tile(low, n), np.tile(high, n), dtype=np.float32)
    act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2 * n,), dtype=np.float32)
    return obs_space, act_space


def _reset_options(owner: str, options: dict[str, Any] | None) -> bool:
    """``reset(options=...)``: only ``{"allow_unsafe": bool}`` (start even outside the filter's safe set)."""
    unknown = sorted(set(options or {}) - {"allow_unsafe"})
    if unknown:
        raise ValueError(f"{owner}.reset options: only 'allow_unsafe' is known, got {unknown}")
    return bool((options or {}).get("allow_unsafe", False))


def _check_render_mode(render_mode: str | None, modes: list[str]) -> None:
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be one of {modes} or None, got {render_mode!r}")


def _actions(pipeline: SwarmPipeline, actions: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """Flat actions (batch, 2N) to the pipeline's (batch, robots, 2)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    return a.reshape(pipeline.batch_size, pipeline.n_robots, 2)


def _swarm_info(infos: Any, b: int) -> dict[str, Any]:
    """One swarm's info with the reference action flattened to this env's (2N,) action layout."""
    info = infos.swarm_view(b)
    info["reference_action"] = info["reference_action"].reshape(-1)
    return info


class SwarmCBFEnv(FrontEnd, RenderMixin, gymnasium.Env[NDArray[np.float32], NDArray[np.float32]], EzPickle):
    """The paper's robotic swarm as a single-agent Gymnasium env, with the CBF safety filter in the loop.

    ## Description
    One centralized agent commands all N robots of the swarm. The robots move in the plane with
    m x'' + eta x' = u (eq. 1), integrated exactly over the control period T_c = 0.02 s with the
    input held. Every action is a nominal input for all robots; unless ``gamma=None``, it first goes
    through the control barrier function safety filter (:class:`swarm_env.cbf.SafetyFilter`), which
    changes it as little as possible so that no pair of robots comes closer than the safe distance
    r_s, and the filtered input is what the robots receive. The paper's base model at the current
    state is handed out as ``info["reference_action"]``, in this env's action layout.

    ## Action Space
    ``Box(-1, 1, (2N,), float32)`` (N = ``n_robots``, 20 by default): entries ``2i, 2i+1`` are robot i's
    action; its force is ``action_scale * action[2i:2i+2]`` newtons (``action_scale`` = 32 N), or,
    with ``residual=True``, the base model's input plus that. Actions beyond [-1, 1] are accepted;
    the force is clipped to the actuator box |u_x|, |u_y| <= u_max (200 N). NaN or inf raises ``ValueError``.

    ## Observation Space
    ``Box(low, high, (N D,), float32)``: the task's per-robot observations of robots 0 ... N-1
    concatenated, robot i's at ``[D i, D (i+1))``; with the built-in tasks D = 4 + 5K + 3
    (K = ``n_neighbors``, default 8, so D = 47 and 940 entries; table in ``help(swarm_env.tasks.FieldTask)``).

    ## Rewards
    The mean over robots of the task's per-robot reward (default: progress along the field,
    cohesion, isolation, fragmentation, collision and control terms, all bounded;
    :func:`swarm_env.tasks.field_following_reward`),
    computed with the input actually applied (after the filter). The mean, not the sum, keeps the
    scale independent of N.

    ## Starting State
    The task's start state (default: the configured layout, Case 1's 5 x 4 grid at spacing r_c,
    centred on the origin, every coordinate perturbed uniformly by +-``init_noise`` = 0.1 m, at rest).
    The same seed gives the same swarm as the PettingZoo env and swarm 0 of the vector envs.

    ## Episode End
    The task's termination (none for the built-ins). Truncation after ``max_episode_steps`` control
    periods (1500 = 30 s when made by ``gymnasium.make("SwarmCBF-v0")``), by the ``TimeLimit``
    wrapper, not by the env itself; ``config.max_steps`` is not used by this env.

    ## Infos
    ``reference_action`` (the paper's controller in action units, flat (2N,): eq. 14 with the filter
    on, eq. 2 off; stepping with it reproduces that controller), ``min_distance`` (m), ``collisions``
    (pairs closer than r_s - 1e-8 m), ``time`` (s), after a step ``applied_force`` ((N, 2) newtons) and
    ``cost`` ((N,): each robot's safety cost, :func:`swarm_env.infos.robot_cost`; sum it for the swarm's), the
    task's extra info and, with the filter on, ``cbf``: ``feasible_fraction``, ``fallback_count``,
    ``mean_intervention`` (mean over robots of ||u_safe - u_nominal|| / action_scale), ``unsafe_count``
    (robots outside the filter's safe set, :mod:`swarm_env.safe_set`), ``filtered`` and the per-robot
    report arrays (``u_nominal``, ``u_safe``, ``intervention``, ``n_active``, ``n_constraints``,
    ``min_h``, ``feasible``, ``fallback``, ``unsafe``, ``status`` codes).

    ## Arguments
    ``SwarmCBFEnv(config=None, *, task=None, control=None, render_mode=None, **kwargs)``: a
    :class:`swarm_env.SwarmConfig` or paper case (default: Case 1); ``task``, a task name or
    :class:`swarm_env.tasks.Task`; the control spec's fields as keywords, the same in every front end
    (:class:`swarm_env.control.ControlSpec`): ``gamma`` (default 5.0 here; ``None`` turns the filter
    off), ``condition`` (``"sampled"``, exact under the zero-order hold, or ``"paper"``, eq. 12),
    ``backend``, ``action_scale``, ``residual``, ``intervention_penalty``, ``filter_options``; or a whole
    ``control=ControlSpec(...)``. Any other keyword overrides a :class:`swarm_env.SwarmConfig` field
    (a misspelled keyword raises ``TypeError``).

    >>> from swarm_env.gym_env import SwarmCBFEnv
    >>> env = SwarmCBFEnv(gamma=None, n_robots=6, layout="hexagonal")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((282,), (12,))
    >>> obs, reward, terminated, truncated, info = env.step(info["reference_action"])

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        config: SwarmConfig | int | None = None,
        *,
        task: Any = None,
        control: ControlSpec | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        EzPickle.__init__(self, config, task=task, control=control, render_mode=render_mode, **kwargs)
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.pipeline = _pipeline("SwarmCBFEnv", config, task, control, kwargs)
        self.config = self.pipeline.config
        self.metadata = real_time_metadata(self.metadata, self.config)
        self.render_mode = render_mode
        self.observation_space, self.action_space = _spaces(self.pipeline)  # type: ignore[assignment]
        self._action_shape = (2 * self.config.n_robots,)
        self._renderer: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        allow = _reset_options("SwarmCBFEnv", options)
        self.pipeline.np_random = self.np_random  # one generator: Gymnasium's, seeded above
        obs, infos = self.pipeline.reset(allow_unsafe=allow)
        if self.render_mode == "human":
            self.render()
        return obs.reshape(1, -1)[0], _swarm_info(infos, 0)

    def step(self, action: NDArray[np.float32]) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        obs, rewards, terminated, truncated, infos = self.pipeline.step(_actions(self.pipeline, action, self._action_shape))
        if self.render_mode == "human":
            self.render()
        return obs.reshape(1, -1)[0], float(rewards[0].mean()), bool(terminated[0]), False, _swarm_info(infos, 0)

    def state(self) -> NDArray[np.float64]:
        """Positions and velocities (robots, 4): x, y, v_x, v_y."""
        return self.pipeline.state()[0]


class SwarmCBFVectorEnv(FrontEnd, VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """``num_envs`` copies of :class:`SwarmCBFEnv` stepped as one batched :class:`~swarm_env.pipeline.SwarmPipeline`.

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
    ((4, 282), (4, 12))
    >>> obs, rewards, terminations, truncations, infos = envs.step(infos["reference_action"])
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
        config: SwarmConfig | int | None = None,
        *,
        max_episode_steps: int = 1500,
        task: Any = None,
        control: ControlSpec | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        for name, value in (("num_envs", num_envs), ("max_episode_steps", max_episode_steps)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        _check_render_mode(render_mode, self.metadata["render_modes"])
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.pipeline = _pipeline(
            "SwarmCBFVectorEnv", config, task, control, kwargs, batch_size=self.num_envs, max_episode_steps=self.max_episode_steps
        )
        self.config = self.pipeline.config
        self.metadata = real_time_metadata(self.metadata, self.config)
        self.render_mode = render_mode
        single_obs, single_act = _spaces(self.pipeline)
        self.single_observation_space, self.single_action_space = single_obs, single_act
        self.observation_space = batch_space(single_obs, self.num_envs)
        self.action_space = batch_space(single_act, self.num_envs)
        self._action_shape = (self.num_envs, 2 * self.config.n_robots)
        self._prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        self._allow_unsafe = False
        self._renderer: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        allow = self._allow_unsafe = _reset_options("SwarmCBFVectorEnv", options)  # kept for the autoresets
        self.pipeline.np_random = self.np_random
        obs, infos = self.pipeline.reset(allow_unsafe=allow)
        self._prev_done = np.zeros(self.num_envs, dtype=np.bool_)
        return obs.reshape(self.num_envs, -1), self._batched(infos, np.zeros(self.num_envs, dtype=np.bool_))

    def step(
        self, actions: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        obs, rewards, terminations, truncations, infos = self.pipeline.step(_actions(self.pipeline, actions, self._action_shape))
        rewards = rewards.mean(axis=1)
        reset = self._prev_done
        if reset.any():  # NEXT_STEP autoreset of the sub-envs that ended on the previous step
            obs, fresh = self.pipeline.reset(indices=np.flatnonzero(reset), allow_unsafe=self._allow_unsafe)
            infos.take_from(fresh, reset)
            rewards[reset] = 0.0
            terminations[reset] = False
            truncations[reset] = False
        self._prev_done = terminations | truncations
        return obs.reshape(self.num_envs, -1), rewards, terminations, truncations, self._batched(infos, reset)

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
        frames = (draw_swarm(self._renderer, self.pipeline, i) for i in range(self.num_envs))
        return tuple(cast(NDArray[np.uint8], f) for f in frames)  # rgb_array only: never None

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def state(self) -> NDArray[np.float64]:
        """Positions and velocities of every sub-env, (num_envs, robots, 4)."""
        return self.pipeline.state()

    def _batched(self, infos: Any, reset: NDArray[np.bool_]) -> dict[str, Any]:
        """Batched infos with ``SyncVectorEnv``'s masks; step-only entries only for the sub-envs that were stepped."""
        everyone = np.ones(self.num_envs, dtype=np.bool_)
        stepped = ~reset
        out: dict[str, Any] = {}
        for key, value in infos.swarm.items():
            if key in STATE_KEYS:
                out[key], out["_" + key] = value, everyone.copy()
            elif key != "cbf":  # the task's step info: not for the sub-envs whose step was discarded
                out[key] = np.where(stepped, value, np.zeros((), value.dtype)).astype(value.dtype)
                out["_" + key] = stepped.copy()
        for key, value in infos.robot.items():
            if key == "cbf":
                continue
            if key == "reference_action":
                out[key], out["_" + key] = value.reshape(self.num_envs, -1), everyone.copy()
            else:  # step-only entries (applied_force)
                out[key] = np.where(stepped.reshape((-1,) + (1,) * (value.ndim - 1)), value, 0).astype(value.dtype)
                out["_" + key] = stepped.copy()
        if "cbf" in infos.swarm:
            cbf: dict[str, Any] = {}
            for part in (infos.swarm["cbf"], infos.robot["cbf"]):
                for key, value in part.items():
                    mask = stepped.reshape((-1,) + (1,) * (value.ndim - 1))
                    cbf[key] = np.where(mask, value, np.zeros((), value.dtype)).astype(value.dtype)
                    cbf["_" + key] = stepped.copy()
            out["cbf"], out["_cbf"] = cbf, stepped.copy()
        return out
