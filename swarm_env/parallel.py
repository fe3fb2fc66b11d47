"""PettingZoo parallel front end: every robot of the swarm is an agent."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from swarm_env._render_mixin import RenderMixin
from swarm_env.config import SwarmConfig
from swarm_env.core import SwarmCore
from swarm_env.observations import local_observations, obs_bounds, step_with_rewards

__all__ = ["SwarmParallelEnv", "parallel_env"]


class SwarmParallelEnv(RenderMixin, ParallelEnv):
    """The paper's robotic swarm as a PettingZoo ``ParallelEnv``: one agent per robot.

    ## Description
    Robots ``robot_0 ... robot_{N-1}`` move in the plane with m x'' + eta x' = u (eq. 1), integrated
    exactly over the control period T_c = 0.02 s with the input held. Each step, every robot chooses
    its control input u_i. The paper's base model (eqs. 2-5: obstacle, inter-robot and attractant
    terms) is computed for every robot at every state and handed out as
    ``infos[agent]["reference_action"]``, so a policy can imitate it, learn a residual on it, or be
    compared with it; :class:`swarm_env.BaseModelPolicy` simply returns it.

    ## Action Space
    ``Box(-u_max, u_max, (2,), float32)``: the force u_i = (u_x, u_y) in newtons (u_max = 200 N by
    default; ``u_max=None`` gives an unbounded Box). Actions outside the box are clipped to it before
    they reach the dynamics (``infos[agent]["applied_action"]`` is what was applied); NaN or inf
    raises ``ValueError``.

    ## Observation Space
    ``Box(low, high, (4 + 5K + 3,), float32)`` with K = ``n_neighbors`` (default 8, so 47 entries),
    only what the robot senses locally:

    | index          | meaning                                                   | min        | max       |
    |----------------|-----------------------------------------------------------|------------|-----------|
    | 0, 1           | own velocity v_x, v_y (m/s)                               | -v_max     | v_max     |
    | 2, 3           | field direction grad c / ‖grad c‖ (0 where grad c = 0)     | -1         | 1         |
    | 4+5k, 5+5k     | k-th nearest neighbour within r_v: x_j - x_i (m)          | -r_v       | r_v       |
    | 6+5k, 7+5k     | its relative velocity v_j - v_i (m/s)                     | -2 v_max   | 2 v_max   |
    | 8+5k           | 1 if slot k holds a neighbour, else 0 (slot all zeros)    | 0          | 1         |
    | 4+5K, 5+5K     | nearest obstacle point relative to the robot (m)          | -s_o       | s_o       |
    | 6+5K           | 1 if an obstacle is within s_o = max(d_o, r_v), else 0    | 0          | 1         |

    v_max = 1.01 u_max / eta: with a box-bounded input the zero-order-hold velocity update is a convex
    combination of v and u / eta, so robots starting at rest never exceed u_max / eta per axis
    (infinite if ``u_max=None``). Neighbours are sorted nearest first.

    ## Rewards
    Per robot, weights from ``config.reward`` (:class:`swarm_env.RewardWeights`):
    ``progress * (velocity along the field direction) - cohesion * mean (‖x_ij‖ - r_c)^2
    - collision * (#robots closer than r_s) - control * (‖u_i‖ / u_max)^2``.
    See :func:`swarm_env.observations.task_rewards`.

    ## Starting State
    The configured layout (Case 1: a 5 x 4 grid at spacing r_c) centred on the origin, every
    coordinate perturbed uniformly by +-``init_noise`` (0.1 m), all velocities zero.

    ## Episode End
    No termination; all agents are truncated after ``max_steps`` control periods (1500 = 30 s).

    ## Infos
    ``reference_action`` (eq. 2 at the current state, float64 (2,)), ``applied_action`` (after
    clipping; after a step), ``min_distance`` (the swarm's minimum inter-robot distance),
    ``collisions`` (the swarm's number of pairs closer than r_s), ``time`` (s).

    ## Arguments
    ``parallel_env(config=None, render_mode=None, **overrides)``: a :class:`swarm_env.SwarmConfig`
    (default: the paper's Case 1) and any of its fields as keyword overrides; a misspelled keyword
    raises ``TypeError``.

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

    def __init__(self, config: SwarmConfig | None = None, render_mode: str | None = None, **overrides: Any) -> None:
        if config is None:
            config = SwarmConfig.paper_case(1)
        if not isinstance(config, SwarmConfig):
            raise TypeError(f"config must be a SwarmConfig or None, got {type(config).__name__}")
        self.config = config.replace(**overrides) if overrides else config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        n = self.config.n_robots
        self.possible_agents = [f"robot_{i}" for i in range(n)]
        self.agents: list[str] = []
        self.core = SwarmCore(self.config, batch_size=1)
        low, high = obs_bounds(self.config)
        self._obs_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        u = np.inf if self.config.u_max is None else self.config.u_max
        self._act_space = gymnasium.spaces.Box(-u, u, shape=(2,), dtype=np.float32)
        self.observation_spaces = {a: self._obs_space for a in self.possible_agents}
        self.action_spaces = {a: self._act_space for a in self.possible_agents}
        self.state_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(n, 4), dtype=np.float64)
        self._np_random: np.random.Generator | None = None
        self._renderer: Any = None
        self._last_u = np.zeros((1, n, 2))

    # PettingZoo asserts these return the same object on every call: the dicts hold one object each.
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.action_spaces[agent]

    @property
    def np_random(self) -> np.random.Generator:
        """The env's random generator (seeded by ``reset(seed=...)``)."""
        if self._np_random is None:
            self._np_random, _ = seeding.np_random()
        return self._np_random

    # ------------------------------------------------------------------ API
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        self.agents = list(self.possible_agents)
        self.core.reset(self.np_random)
        self._last_u = np.zeros((1, self.config.n_robots, 2))
        if self.render_mode == "human":
            self.render()
        return self._observations(), self._infos(applied=None)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        u = self.actions_to_array(actions)
        applied, rewards_all = step_with_rewards(self.core, u[None])
        self._last_u = applied
        rewards_arr = rewards_all[0]
        obs = self._observations()
        infos = self._infos(applied=applied[0])
        rewards = {a: float(rewards_arr[i]) for i, a in enumerate(self.agents)}
        truncated = bool(self.core.steps[0] >= self.config.max_steps)
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, truncated)
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def actions_to_array(self, actions: dict[str, Any]) -> NDArray[np.float64]:
        """Stack an action dict into (robots, 2) in agent order, checking keys, shapes and finiteness."""
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions missing for live agents {missing[:5]}{'...' if len(missing) > 5 else ''}")
        extra = [a for a in actions if a not in self.possible_agents]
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
        """The base model's input (eq. 2) for every robot at the current state, (robots, 2)."""
        return self.core.base_forces().total[0]

    def state(self) -> NDArray[np.float64]:
        """Global state (robots, 4): x, y, vx, vy of every robot in agent order."""
        return self.core.state()[0]

    # ------------------------------------------------------------------ helpers
    def _observations(self) -> dict[str, NDArray[np.float32]]:
        obs = local_observations(self.core)[0]
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, applied: NDArray[np.float64] | None) -> dict[str, dict[str, Any]]:
        ref = self.reference_actions()
        min_d = float(self.core.min_distance()[0])
        coll = int(self.core.collisions()[0])
        t = float(self.core.time[0])
        infos = {}
        for i, a in enumerate(self.possible_agents):
            info = {"reference_action": ref[i].copy(), "min_distance": min_d, "collisions": coll, "time": t}
            if applied is not None:
                info["applied_action"] = applied[i].copy()
            infos[a] = info
        return infos


def parallel_env(config: SwarmConfig | None = None, render_mode: str | None = None, **overrides: Any) -> SwarmParallelEnv:
    """Create the swarm PettingZoo parallel env (see :class:`SwarmParallelEnv`)."""
    return SwarmParallelEnv(config, render_mode=render_mode, **overrides)
