"""TorchRL front end: a batch of swarms as a multi-agent ``torchrl.envs.EnvBase`` (the VMAS layout).

:class:`SwarmEnv` is a thin adapter over :class:`~swarm_env.pipeline.SwarmPipeline`: the same action
map, safety filter, step, rewards and infos as every other front end, handed out as tensordicts.
Its batch is ``batch_size`` swarms; every robot of a swarm is an agent of the group ``"agents"``:

=================================================  ===============  ==========================================
key                                                shape            what
=================================================  ===============  ==========================================
``("agents", "observation")``                      (B, N, obs_dim)  the task's observation, float32, bounded
``("agents", "action")``                           (B, N, 2)        action units, ``Bounded(-1, 1)``
``("agents", "reward")``                           (B, N, 1)        the task's reward (float32)
``("agents", "cost")``                             (B, N, 1)        the safety cost (see :func:`robot_cost`)
``("agents", "done" | "terminated" | "truncated")``  (B, N, 1)        the swarm's flags, for each of its robots
``"done"``, ``"terminated"``, ``"truncated"``      (B, 1)           the swarm's episode end
``("info", key)``                                  (B,)             per-swarm infos (see :class:`SwarmEnv`)
=================================================  ===============  ==========================================

Requires the ``torchrl`` extra: ``pip install -c constraints.txt "swarm-env[torchrl]"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as exc:  # pragma: no cover - optional extra
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled('swarm_env.torchrl needs torchrl: pip install -c constraints.txt "swarm-env[torchrl]"') from exc

from swarm_env.config import SwarmConfig
from swarm_env.control import ControlSpec
from swarm_env.frontend import FrontEnd, build_pipeline
from swarm_env.pipeline import SwarmPipeline

__all__ = ["GROUP", "REPORT_KEYS", "SwarmEnv", "robot_cost"]

#: The agent group's name (VMAS's and BenchMARL's default for one group of identical agents).
GROUP = "agents"

#: The filter's per-swarm report entries under ``("info", key)``, with the value of a swarm without the
#: filter (the identity: nothing changed, every QP feasible).
REPORT_KEYS: dict[str, float] = {
    "filtered": 0.0,
    "mean_intervention": 0.0,
    "fallback_count": 0.0,
    "unsafe_count": 0.0,
    "feasible_fraction": 1.0,
}


def robot_cost(pipeline: SwarmPipeline, infos: Any) -> NDArray[np.float64]:
    """Each robot's safety cost, (batch, robots): the step's ``infos.robot["cost"]``
    (:func:`swarm_env.infos.robot_cost`), or, for a reset's infos (no step yet), the same function at
    the current state."""
    if "cost" in infos.robot:
        return np.asarray(infos.robot["cost"], dtype=np.float64)
    from swarm_env.infos import robot_cost as state_cost

    return state_cost(pipeline.core, pipeline.control.filter_options.get("obstacle_distance"))


class SwarmEnv(FrontEnd, EnvBase):
    """B swarms of N robots as one TorchRL env; each robot is an agent of the group ``"agents"``.

    Args:
        config: a :class:`~swarm_env.SwarmConfig` or paper case (default: Case 1).
        task: a task name (``"periodic"``, ``"source"``, ``"gap"``, ...) or :class:`~swarm_env.tasks.Task`.
        batch_size: swarms stepped together (>= 1); the env's ``batch_size`` is ``(batch_size,)``.
        max_episode_steps: control periods per episode (truncation; default ``config.max_steps``).
        device: where the tensors go (the simulation runs in numpy on the CPU).
        control: a :class:`~swarm_env.control.ControlSpec`, or its fields as keywords as in every front
            end: ``gamma`` (default 5.0 as in the other training front ends; None: no filter),
            ``condition``, ``backend``, ``action_scale``, ``residual``, ``intervention_penalty``,
            ``filter_options``; any other keyword overrides a SwarmConfig field.

    Per-swarm infos, ``("info", key)`` of shape (B,): ``min_distance`` and ``collisions`` (pairs closer
    than r_s - 1e-8 m) of the state, ``time``, the task's step infos (``success``, ``fragmented``, ...;
    zero after a reset) and the filter's report summary of the step (:data:`REPORT_KEYS`: ``filtered``,
    ``mean_intervention`` = mean ||u_safe - u_nom|| / action_scale, ``fallback_count``,
    ``unsafe_count``, ``feasible_fraction``). ``reset`` with a ``"_reset"`` mask (root (B, 1) or the
    group's (B, N, 1)) resets only those swarms; ``set_seed(s)`` seeds the pipeline's next reset, so
    ``set_seed(s); reset()`` starts as ``parallel_env(...).reset(seed=s)`` does.

    Example:
        >>> from swarm_env.torchrl import SwarmEnv
        >>> env = SwarmEnv(batch_size=4, gamma=5.0, max_episode_steps=20, n_robots=6, layout="hexagonal")
        >>> _ = env.set_seed(0)
        >>> td = env.rollout(3)
        >>> td["next", "agents", "reward"].shape
        torch.Size([4, 3, 6, 1])
        >>> int(td["next", "info", "collisions"].sum())
        0
    """

    def __init__(
        self,
        config: SwarmConfig | int | None = None,
        *,
        task: Any = None,
        batch_size: int = 1,
        max_episode_steps: int | None = None,
        device: Any = "cpu",
        control: ControlSpec | None = None,
        **kwargs: Any,
    ) -> None:
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) or batch_size < 1:
            raise ValueError(f"batch_size must be an int >= 1 (the number of swarms), got {batch_size!r}")
        if max_episode_steps is None:
            max_episode_steps = SwarmConfig.resolve(config).max_steps
        build: dict[str, Any] = {"control": control, "defaults": {"gamma": 5.0}, "max_episode_steps": max_episode_steps}
        self.pipeline = build_pipeline("SwarmEnv", config, task, dict(kwargs), batch_size=int(batch_size), **build)
        # the task's info keys and dtypes, from one step of a one-swarm copy (a task names them only by stepping)
        self._info_dtypes = _probe_infos(build_pipeline("SwarmEnv", config, task, dict(kwargs), batch_size=1, **build))
        super().__init__(device=device, batch_size=torch.Size([int(batch_size)]))
        self.config = self.pipeline.config
        self.n_robots = self.pipeline.n_robots
        self.max_episode_steps = int(max_episode_steps)
        self._pending_seed: int | None = None
        self._make_specs()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, N, dev = self.batch_size[0], self.n_robots, self.device
        low, high = self.pipeline.observation_bounds()
        group = (B, N)
        obs = Bounded(
            low=torch.as_tensor(np.broadcast_to(low, (B, N, low.size)).copy()),
            high=torch.as_tensor(np.broadcast_to(high, (B, N, high.size)).copy()),
            shape=(B, N, low.size),
            dtype=torch.float32,
            device=dev,
        )
        # the cost is an observation entry rather than a second reward: one reward key keeps env.reward_key
        # and every TorchRL/BenchMARL loss as they are (TorchRL has no cost spec of its own)
        cost = Unbounded(shape=(B, N, 1), dtype=torch.float32, device=dev)
        info = Composite(
            {k: Unbounded(shape=(B,), dtype=dt, device=dev) for k, dt in self._info_dtypes.items()}, shape=(B,), device=dev
        )
        self.observation_spec = Composite(
            {GROUP: Composite(observation=obs, cost=cost, shape=group, device=dev), "info": info}, shape=(B,), device=dev
        )
        action = Bounded(low=-1.0, high=1.0, shape=(B, N, 2), dtype=torch.float32, device=dev)
        self.action_spec = Composite({GROUP: Composite(action=action, shape=group, device=dev)}, shape=(B,), device=dev)
        reward = Unbounded(shape=(B, N, 1), dtype=torch.float32, device=dev)
        self.reward_spec = Composite({GROUP: Composite(reward=reward, shape=group, device=dev)}, shape=(B,), device=dev)
        flags = ("done", "terminated", "truncated")
        self.done_spec = Composite(
            {
                **{k: Categorical(2, shape=(B, 1), dtype=torch.bool, device=dev) for k in flags},
                GROUP: Composite(
                    {k: Categorical(2, shape=(B, N, 1), dtype=torch.bool, device=dev) for k in flags}, shape=group, device=dev
                ),
            },
            shape=(B,),
            device=dev,
        )

    @property
    def group_map(self) -> dict[str, list[str]]:
        """The agent group: ``{"agents": ["robot_0", ..., "robot_{N-1}"]}`` (BenchMARL and VMAS read it)."""
        return {GROUP: [f"robot_{i}" for i in range(self.n_robots)]}

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        # the pipeline reseeds at its next reset, so set_seed(s); reset() == parallel_env().reset(seed=s)
        self._pending_seed = None if seed is None else int(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = _reset_mask(tensordict, self.batch_size[0])
        seed, self._pending_seed = self._pending_seed, None
        indices = None if mask is None or mask.all() else np.flatnonzero(mask)
        obs, infos = self.pipeline.reset(seed=seed, indices=indices, allow_unsafe=bool(kwargs.get("allow_unsafe", False)))
        no = np.zeros(self.batch_size[0], dtype=np.bool_)
        return self._output(obs, None, no, no, infos)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action"))
        actions = action.detach().to("cpu", torch.float64).numpy()
        obs, rewards, terminated, truncated, infos = self.pipeline.step(actions)
        return self._output(obs, rewards, terminated, truncated, infos)

    def _output(
        self,
        obs: NDArray[np.float32],
        rewards: NDArray[np.float64] | None,
        terminated: NDArray[np.bool_],
        truncated: NDArray[np.bool_],
        infos: Any,
    ) -> TensorDictBase:
        B, N, dev = self.batch_size[0], self.n_robots, self.device
        term = torch.from_numpy(terminated.copy()).reshape(B, 1)
        trunc = torch.from_numpy(truncated.copy()).reshape(B, 1)
        done = term | trunc
        agents: dict[str, Any] = {
            "observation": _tensor(obs),
            "cost": _tensor(robot_cost(self.pipeline, infos)).unsqueeze(-1),
            "done": done.unsqueeze(1).expand(B, N, 1).clone(),
            "terminated": term.unsqueeze(1).expand(B, N, 1).clone(),
            "truncated": trunc.unsqueeze(1).expand(B, N, 1).clone(),
        }
        if rewards is not None:
            agents["reward"] = _tensor(rewards).unsqueeze(-1)
        # TensorDict._new_unsafe skips the per-entry validation of TensorDict(...): every tensor here is made
        # with its spec's shape and dtype (check_env_specs tests it), and the validation costs as much as
        # the pipeline's own step without the filter
        make = TensorDict._new_unsafe
        source = {
            GROUP: make(agents, batch_size=(B, N)),
            "info": make(self._infos(infos), batch_size=(B,)),
            "done": done,
            "terminated": term,
            "truncated": trunc,
        }
        out = make(source, batch_size=(B,))
        return out if dev is None or dev == torch.device("cpu") else out.to(dev)

    def _infos(self, infos: Any) -> dict[str, torch.Tensor]:
        """The per-swarm infos of the spec from the pipeline's (entries a step has not made yet: zero)."""
        B = self.batch_size[0]
        report = infos.swarm.get("cbf", {})
        out = {}
        for key, dtype in self._info_dtypes.items():
            if key in REPORT_KEYS:
                value = report.get(key, np.full(B, REPORT_KEYS[key]))
            else:
                value = infos.swarm.get(key, np.zeros(B))
            out[key] = torch.from_numpy(np.array(value, dtype=_NUMPY[dtype]).reshape(B))
        return out


_NUMPY = {torch.float32: np.float32, torch.int64: np.int64}


def _tensor(value: NDArray[Any]) -> torch.Tensor:
    """A float32 tensor owning a copy of ``value`` (the pipeline may reuse its arrays). ``torch.tensor`` on
    an ndarray takes a slower path than ``from_numpy`` of a fresh numpy copy."""
    return torch.from_numpy(np.array(value, dtype=np.float32))


def _probe_infos(pipeline: SwarmPipeline) -> dict[str, torch.dtype]:
    """Every per-swarm info key of a step and its tensor dtype (float32, int64 for counts)."""
    pipeline.reset(seed=0, allow_unsafe=True)
    _, _, _, _, infos = pipeline.step(np.zeros((1, pipeline.n_robots, 2)))
    keys = [k for k in infos.swarm if k != "cbf"] + list(REPORT_KEYS)
    out = {}
    for key in keys:
        value = np.asarray(infos.swarm.get(key, infos.swarm.get("cbf", {}).get(key, 0.0)))
        integral = key.endswith("_count") or key == "collisions" or np.issubdtype(value.dtype, np.integer)
        out[key] = torch.int64 if integral else torch.float32
    return out


def _reset_mask(tensordict: TensorDictBase | None, batch: int) -> NDArray[np.bool_] | None:
    """The swarms a partial reset asks for: the root ``"_reset"`` (B, 1) or any robot's ``("agents", "_reset")``."""
    if tensordict is None:
        return None
    mask = None
    for key in ("_reset", (GROUP, "_reset")):
        value = tensordict.get(key, None)
        if value is not None:
            m = value.reshape(batch, -1).any(dim=1).cpu().numpy()
            mask = m if mask is None else mask | m
    return mask
