"""PettingZoo front end: every robot of the swarm is an agent (a thin adapter over the pipeline)."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.utils import EzPickle
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from swarm_env._render_mixin import RenderMixin, real_time_metadata
from swarm_env.config import SwarmConfig
from swarm_env.control import ControlSpec, warn_deprecated
from swarm_env.frontend import FrontEnd, build_pipeline

__all__ = ["SwarmParallelEnv", "env", "parallel_env"]


class SwarmParallelEnv(FrontEnd, RenderMixin, ParallelEnv, EzPickle):
    """The paper's robotic swarm as a PettingZoo ``ParallelEnv``: one agent per robot.

    ## Description
    Robots ``robot_0 ... robot_{N-1}`` move in the plane with m x'' + eta x' = u (eq. 1), integrated
    exactly over the control period T_c = 0.02 s with the input held. Each step, every robot chooses
    its action. The paper's base model (eqs. 2-5) is computed for every robot at every state and
    handed out as ``infos[agent]["reference_action"]`` in action units, so a policy can imitate it,
    learn a residual on it, or be compared with it; :class:`swarm_env.BaseModelPolicy` returns it,
    which reproduces the paper's controller exactly. Everything runs through
    :class:`swarm_env.pipeline.SwarmPipeline` (``env.pipeline``), shared with every other front end.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: robot i's force is ``action_scale * action`` newtons
    (``action_scale`` = 32 N by default), or, with ``residual=True``, the base model's input plus
    that. Actions beyond [-1, 1] are accepted; the force is clipped to the actuator box
    ``|u_x|, |u_y| <= u_max`` (200 N) before it reaches the dynamics (``infos[agent]["applied_force"]``
    is what was applied, in newtons). NaN or inf raises ``ValueError``.

    ## Observation Space
    The task's observation (default: :class:`swarm_env.tasks.FieldTask`'s local observation,
    ``Box(low, high, (4 + 5K + 3,), float32)``, 47 entries for K = 8; the table is in
    ``help(swarm_env.tasks.FieldTask)``): own velocity, field direction, the K nearest neighbours'
    relative positions and velocities with masks, the nearest obstacle point.

    ## Rewards
    The task's per-robot reward (default: :func:`swarm_env.tasks.field_following_reward`: progress
    along the field, cohesion, isolation, fragmentation, collision and control terms, all bounded).

    ## Starting State
    The task's start state (default: the configured layout, Case 1's 5 x 4 grid at spacing r_c,
    centred on the origin, every coordinate perturbed uniformly by +-``init_noise`` = 0.1 m, at rest).

    ## Episode End
    The task's termination (none for the built-ins); all agents are truncated after
    ``max_episode_steps`` control periods (default ``config.max_steps`` = 1500, 30 s).

    ## Infos
    ``reference_action`` (the base model in action units at the current state: eq. 2, or eq. 14
    behind :class:`swarm_env.wrappers.CBFSafetyFilter`), ``applied_force`` (N, after a step),
    ``min_distance`` and ``collisions`` (the swarm's minimum inter-robot distance and pairs closer
    than r_s - 1e-8 m, :data:`swarm_env.core.COLLISION_TOL`), ``time`` (s), after a step ``cost``
    (the robot's safety cost, Safety-Gymnasium's convention: the other robots closer than r_s plus 1
    if it is within r_s / 2 of an obstacle; :func:`swarm_env.infos.robot_cost`), and the task's extra info.

    ## Arguments
    ``parallel_env(config=None, render_mode=None, *, task=None, max_episode_steps=None, control=None, **kwargs)``:
    a :class:`swarm_env.SwarmConfig` or paper case (default: Case 1); ``task``, a task name or
    :class:`swarm_env.tasks.Task`; the control spec's fields as keywords (``gamma`` puts every action
    behind the CBF safety filter, default None: no filter; ``condition``, ``backend``,
    ``action_scale``, ``residual``, ``intervention_penalty``, ``filter_options``: see
    :class:`swarm_env.control.ControlSpec`) or a whole ``control=ControlSpec(...)``; any other keyword
    overrides a :class:`swarm_env.SwarmConfig` field (a misspelled keyword raises ``TypeError``).

    >>> import swarm_env
    >>> env = swarm_env.parallel_env(n_robots=6, layout="hexagonal")
    >>> obs, infos = env.reset(seed=0)
    >>> obs["robot_0"].shape
    (47,)
    >>> actions = {a: infos[a]["reference_action"] for a in env.agents}
    >>> obs, rewards, terminations, truncations, infos = env.step(actions)

    ## Version History
    * v0: initial release.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["human", "rgb_array"],
        "name": "swarm_v0",
        "render_fps": 50,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: SwarmConfig | int | None = None,
        render_mode: str | None = None,
        *,
        task: Any = None,
        control: ControlSpec | None = None,
        max_episode_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        EzPickle.__init__(self, config, render_mode, task=task, control=control, max_episode_steps=max_episode_steps, **kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if "max_steps" in kwargs:
            warn_deprecated(
                "parallel_env(max_steps=...) is renamed max_episode_steps=..., as in every other front end; "
                "the old name goes in the next release"
            )
            if max_episode_steps is not None:
                raise TypeError("give max_episode_steps= or its former name max_steps=, not both")
            max_episode_steps = kwargs["max_steps"]
        elif max_episode_steps is not None:
            kwargs["max_steps"] = max_episode_steps  # config.max_steps is the PettingZoo env's episode length
        else:
            max_episode_steps = SwarmConfig.resolve(config).max_steps
        self.pipeline = build_pipeline("parallel_env", config, task, kwargs, max_episode_steps=max_episode_steps, control=control)
        self.config = self.pipeline.config
        self.metadata = real_time_metadata(self.metadata, self.config)  # type: ignore[misc]  # per instance: T_c
        self.render_mode = render_mode
        n = self.config.n_robots
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        low, high = self.pipeline.observation_bounds()
        obs_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        act_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # PettingZoo asserts these return the same object on every call: the dicts hold one object each.
        self.observation_spaces = dict.fromkeys(self.possible_agents, obs_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, act_space)
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(n, 4), dtype=np.float64)
        self._renderer: Any = None

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.action_spaces[agent]

    @property
    def np_random(self) -> np.random.Generator:
        """The env's random generator (seeded by ``reset(seed=...)``)."""
        return self.pipeline.np_random

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        # options: {"allow_unsafe": True} starts even outside the filter's safe set; others are ignored
        # (PettingZoo's API test passes some)
        allow = bool((options or {}).get("allow_unsafe", False))
        obs, infos = self.pipeline.reset(seed=seed, allow_unsafe=allow)
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        return self._per_agent(obs[0]), dict(zip(self.possible_agents, infos.agents(0)))

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            if not self.pipeline._started:
                raise RuntimeError("step() before reset(): call reset(seed=...) first")
            raise RuntimeError("step() called on a finished episode: call reset() first")
        obs, rewards, terminated, truncated, infos = self.pipeline.step(self.actions_to_array(actions)[None])
        agents = self.possible_agents
        done = bool(terminated[0] or truncated[0])
        out = (
            self._per_agent(obs[0]),
            {a: float(rewards[0, i]) for i, a in enumerate(agents)},
            dict.fromkeys(agents, bool(terminated[0])),
            dict.fromkeys(agents, bool(truncated[0])),
            dict(zip(agents, infos.agents(0))),
        )
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return out

    def actions_to_array(self, actions: dict[str, Any]) -> NDArray[np.float64]:
        """Stack an action dict into (robots, 2) in agent order, checking keys, shapes and finiteness."""
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions missing for live agents {missing[:5]}{'...' if len(missing) > 5 else ''}")
        known = self.__dict__.get("_known_agents")
        if known is None:  # a set: one lookup per key, however many agents
            known = self.__dict__["_known_agents"] = frozenset(self.possible_agents)
        extra = [a for a in actions if a not in known]
        if extra:
            raise ValueError(f"actions given for unknown agents {extra[:5]}")
        u = np.zeros((self.config.n_robots, 2))
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act = np.asarray(actions[a], dtype=np.float64)
                if act.shape != (2,):
                    raise ValueError(f"action of {a} must have shape (2,), got {act.shape}")
                u[i] = act
        if not np.all(np.isfinite(u)):
            raise ValueError("actions must be finite (got NaN or inf)")
        return u

    def reference_actions(self) -> NDArray[np.float64]:
        """The paper's controller in action units at the current state, (robots, 2) (what infos carry)."""
        return self.pipeline.reference_actions()[0]

    def state(self) -> NDArray[np.float64]:
        """Global state (robots, 4): x, y, vx, vy of every robot in agent order."""
        return self.pipeline.state()[0]

    def _per_agent(self, obs: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}


def parallel_env(config: SwarmConfig | None = None, render_mode: str | None = None, **kwargs: Any) -> SwarmParallelEnv:
    """Create the swarm PettingZoo parallel env (see :class:`SwarmParallelEnv`)."""
    return SwarmParallelEnv(config, render_mode=render_mode, **kwargs)


def env(config: SwarmConfig | None = None, render_mode: str | None = None, **kwargs: Any):
    """The same env as an AEC env (``pettingzoo.utils.parallel_to_aec``): robots act one after another
    within a step, and the swarm moves when the last robot has acted.

    >>> import swarm_env
    >>> aec = swarm_env.env(n_robots=4)
    >>> aec.reset(seed=0)
    >>> aec.agent_selection
    'robot_0'
    """
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(config, render_mode=render_mode, **kwargs))
