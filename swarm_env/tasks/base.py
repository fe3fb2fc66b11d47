"""Tasks as scenarios (in the spirit of VMAS's ``Scenario``): what a swarm is asked to do.

A :class:`Task` gives the initial state, the field and obstacles (by adjusting the
:class:`~swarm_env.SwarmConfig`), each robot's observation, the rewards, termination and per-step
info. The control pipeline (:class:`swarm_env.pipeline.SwarmPipeline`) calls it on whole batches,
so every front end (PettingZoo, Gymnasium, the SB3 VecEnv, the sweep) runs the same task code.
A new task is one subclass; see ``examples/custom_task.py``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig, sample_initial_positions
from swarm_env.core import PairSummary, SwarmCore
from swarm_env.tasks.observations import local_observations, obs_bounds, obs_labels

__all__ = [
    "CONTROL_OBS_BOUNDS",
    "CONTROL_OBS_LABELS",
    "OBS_BLOCKS",
    "SITUATION_OBS_BOUNDS",
    "SITUATION_OBS_LABELS",
    "StepContext",
    "Task",
    "Transition",
    "situation_entries",
]

Array = NDArray[np.float64]

#: The control entries appended to the observation of a task with ``observe_control``
#: (:meth:`swarm_env.pipeline.SwarmPipeline.control_observation`).
CONTROL_OBS_LABELS = ("cbf_log10_gamma", "cbf_on", "cbf_paper_condition")
CONTROL_OBS_BOUNDS = (np.array([-3.0, 0.0, 0.0], dtype=np.float32), np.array([3.0, 1.0, 1.0], dtype=np.float32))
#: The situation entries appended after those of a task with ``observe_situation``
#: (:meth:`swarm_env.pipeline.SwarmPipeline.situation_observation`): the robot's position in the
#: task's frame (:meth:`Task.origin`) and the swarm's clock.
SITUATION_OBS_LABELS = ("situation_x", "situation_y", "situation_time")
SITUATION_OBS_BOUNDS = (np.array([-np.inf, -np.inf, 0.0], dtype=np.float32), np.full(3, np.inf, dtype=np.float32))

#: The blocks that can follow a task's own observation entries, in their order: name -> (labels, bounds).
OBS_BLOCKS = {"control": (CONTROL_OBS_LABELS, CONTROL_OBS_BOUNDS), "situation": (SITUATION_OBS_LABELS, SITUATION_OBS_BOUNDS)}


def situation_entries(core: SwarmCore, origin: tuple[float, float]) -> NDArray[np.float32]:
    """Every robot's situation entries, (batch, robots, 3) float32: its position relative to ``origin``
    (m) and its swarm's time since reset (s)."""
    rel = core.positions - np.asarray(origin, dtype=np.float64)
    clock = np.broadcast_to(core.time[:, None, None], (*rel.shape[:2], 1))
    return np.concatenate([rel, clock], axis=-1).astype(np.float32)


@dataclass(frozen=True)
class Transition:
    """What one control period did (:meth:`swarm_env.pipeline.SwarmPipeline.advance`).

    Attributes:
        prev_positions: positions before the step, (batch, robots, 2).
        prev_direction: the field direction at the robots before the step (what they observed), (batch, robots, 2).
        u_nominal: the input the policy asked for, after the action map, in newtons (batch, robots, 2).
        u_applied: the input the robots received (after the filter and the actuator box), newtons.
        report: the safety filter's :class:`~swarm_env.cbf.CBFReport` for the filtered swarms, or None.
        filtered: which swarms went through the filter, (batch,) bool.
        prev_pairs: the pair summary of the state before the step, a
            :class:`~swarm_env.core.PairSummary` ``(f_F, min_distance (batch,), collisions (batch,))``
            as :meth:`~swarm_env.core.SwarmCore.pair_summary` gives it, if the step computed or used it
            (the base model's pair term of residual swarms, the paper condition's one-kernel step), else None.
    """

    prev_positions: Array
    prev_direction: Array
    u_nominal: Array
    u_applied: Array
    report: Any
    filtered: NDArray[np.bool_]
    prev_pairs: PairSummary | None = field(default=None, kw_only=True, repr=False)


@dataclass(frozen=True)
class StepContext(Transition):
    """What a task sees of one batched step: the :class:`Transition`, plus

    Attributes:
        core: the :class:`~swarm_env.core.SwarmCore` at the new state (``core.geometry`` gives its cached pair geometry).
        action_scale: newtons per unit of action.
    """

    core: SwarmCore
    action_scale: float


class Task:
    """Base class of tasks. Override :meth:`reward` (required) and whatever else differs.

    The defaults: the configuration unchanged, the configured layout with its perturbation as the
    start, the local observation of :func:`~swarm_env.tasks.observations.local_observations`, no
    termination, no extra info. Every method works on whole batches.
    """

    #: The name the front ends accept for this task (``task="..."``).
    name: ClassVar[str] = "custom"

    #: Append the filter's gamma (log10, clipped to [-3, 3]; 0 without the filter), whether the swarm
    #: runs behind it, and whether its condition is "paper" to every robot's observation (3 entries
    #: after the task's own, :data:`CONTROL_OBS_LABELS`), so a policy can condition on them.
    observe_control: bool = False

    #: Append the robot's position relative to :meth:`origin` (m) and the swarm's time since its reset (s)
    #: to every robot's observation (3 entries after the control entries, :data:`SITUATION_OBS_LABELS`):
    #: what a robot with a localization and a clock knows, and the local observation does not. Off in
    #: the built-in tasks.
    observe_situation: bool = False

    def origin(self) -> tuple[float, float]:
        """The point the situation entries measure positions from (the gap task: the opening's centre)."""
        return (0.0, 0.0)

    def configure(self, config: SwarmConfig) -> SwarmConfig:
        """The configuration the task runs in: set the field and obstacles here. Called once per front end."""
        return config

    def initial_state(self, config: SwarmConfig, rng: np.random.Generator, k: int) -> tuple[Array, Array | None]:
        """Start states of ``k`` swarms: positions (k, robots, 2) and velocities (or None for rest)."""
        return sample_initial_positions(config, rng, k), None

    def reset(self, core: SwarmCore, indices: NDArray[np.int64]) -> None:
        """Called after the swarms at ``indices`` were reset (for tasks that keep per-episode state).

        Each pipeline runs its own (shallow) copy of the task, so per-episode state kept on ``self``
        is the pipeline's own."""

    def update(self, ctx: StepContext) -> None:
        """Called once per step before :meth:`reward`, :meth:`terminated` and :meth:`info`, to update
        per-episode state (e.g. which robots have passed a gap) from the step."""

    def observation_bounds(self, config: SwarmConfig) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Low and high bounds of one robot's observation vector."""
        return obs_bounds(config)

    def observation_labels(self, config: SwarmConfig) -> list[str]:
        """A name for every entry of one robot's observation."""
        return obs_labels(config)

    def observe(self, core: SwarmCore) -> NDArray[np.float32]:
        """Every robot's observation, (batch, robots, obs_dim) float32."""
        return local_observations(core)

    def reward(self, ctx: StepContext) -> Array:
        """Per-robot reward of the step, (batch, robots)."""
        raise NotImplementedError(f"{type(self).__name__} must define reward(ctx)")

    def terminated(self, ctx: StepContext) -> NDArray[np.bool_]:
        """Which swarms' episodes ended (success or failure), (batch,). Time limits are the front end's."""
        return np.zeros(ctx.core.batch_size, dtype=np.bool_)

    def info(self, ctx: StepContext) -> dict[str, NDArray[Any]]:
        """Extra per-swarm info of the step: {key: array (batch,)}."""
        return {}

    def spec(self) -> dict[str, Any]:
        """The task's name and parameters (JSON-friendly), recorded with results."""
        params = {k: v for k, v in vars(self).items() if not k.startswith("_")}
        return {"name": self.name, **{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in params.items()}}

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({params})"
