"""The gap task: pass an opening narrower than the swarm (the paper's motivation for deformability)."""

from __future__ import annotations

import math
import numbers
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.tasks.base import StepContext
from swarm_env.tasks.builtin import FieldTask, RewardWeights, _state, field_following_reward, fragmented

__all__ = ["GapTask"]

Array = NDArray[np.float64]


class GapTask(FieldTask):
    """Pass a gap narrower than the swarm: the paper's motivation (deform to get through narrow spaces).

    Two wall segments on the line x = ``wall_x`` leave an opening of ``gap`` metres around y = 0
    (2 m by default: the 5 x 4 grid of Case 1 is 3 m wide, so it must reshape to pass); a source
    field behind the wall (at ``source``) draws the swarm through. The swarm starts centred at
    (``start_x``, 0), or farther back where its front would start closer than r_s to the wall (a long
    swarm, e.g. Case 2's). Robots keep r_s / 2 from the walls behind the CBF filter, so the free opening
    for robot centres is ``gap - r_s``.

    ## Passing
    A robot has gone *through* the opening when it crosses x = wall_x forwards with |y| < gap / 2
    at the crossing (crossing back clears it; going round a wall's end never sets it). It has
    *passed* when it is through and at least ``clearance`` metres behind the wall.

    ## Observation
    As :class:`FieldTask` (the obstacle entries see the wall ends), with the filter's gamma and
    condition appended by default (``observe_control=True``: 50 entries for K = 8), so one policy
    can train across gamma. ``observe_situation=True`` appends each robot's position relative to
    the opening's centre (wall_x, 0) and the swarm's time since reset (3 entries after the control ones).

    ## Reward
    :func:`field_following_reward` whose progress is the step's decrease of each robot's distance
    d_i to its goal, a potential of the state (positions and the through flags):

    * not through, before the wall: the distance to the free opening (the segment x = wall_x,
      |y| <= (gap - r_s) / 2) plus ``clearance``;
    * not through, behind the wall (it went round an end): the same plus ``2 wall_length``;
    * through: max(wall_x + clearance - x, 0), so 0 once passed.

    and the success term: ``reward.success`` when a robot has passed in a connected swarm, given
    back if it stops counting (the swarm tears, the robot goes back). Both are potential
    differences: standing still or going back and forth earns nothing over an episode, and an
    episode's return is ``reward.success`` times its final success plus its final goal distances
    against its first (and the bounded per-step terms). The episode terminates when every robot has
    passed and the swarm is connected: from there the goal distances are 0 and every robot counts,
    so no reward remains to be earned and ending forfeits none.

    ## Success, info
    ``success`` = the fraction of robots that passed, or 0 while the swarm's r_v neighbour graph is
    split (a swarm that gets through by fragmenting has not passed). Info per swarm: ``success``,
    ``passed`` (the fraction passed, fragmented or not), ``through`` (the fraction through the
    opening), ``fragmented``, ``max_extent``.

    Args:
        gap: width of the opening (m, > 0). wall_x: x of the wall. wall_length: length of each wall
            segment (m). source: the source behind the wall. start_x: x of the swarm's start centre.
        clearance: how far behind the wall a robot that went through has passed (m, >= 0).
        reward: :class:`RewardWeights`.
        observe_control: append the filter's gamma and condition to the observation.
        observe_situation: append the robot's position relative to the opening's centre and the
            swarm's clock (:attr:`~swarm_env.tasks.Task.observe_situation`).
    """

    name: ClassVar[str] = "gap"

    def __init__(
        self,
        gap: float = 2.0,
        wall_x: float = 0.0,
        wall_length: float = 10.0,
        source: tuple[float, float] = (6.0, 0.0),
        start_x: float = -3.0,
        reward: RewardWeights | None = None,
        clearance: float = 1.0,
        observe_control: bool = True,
        observe_situation: bool = False,
    ) -> None:
        super().__init__(reward, observe_control=observe_control)
        if not isinstance(observe_situation, bool):
            raise TypeError(f"observe_situation must be a bool, got {observe_situation!r}")
        self.observe_situation = observe_situation
        for name, value in (("gap", gap), ("wall_length", wall_length)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0 (m), got {value!r}")
        for name, value in (("wall_x", wall_x), ("start_x", start_x)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        bad_clearance = isinstance(clearance, bool) or not isinstance(clearance, numbers.Real)
        if bad_clearance or not (math.isfinite(clearance) and clearance >= 0):
            raise ValueError(f"clearance must be a number >= 0 (m), got {clearance!r}")
        if start_x >= wall_x:
            raise ValueError(f"start_x must be before the wall (start_x < wall_x = {wall_x}), got {start_x!r}")
        src = np.asarray(source, dtype=np.float64)
        if src.shape != (2,) or not np.all(np.isfinite(src)) or src[0] <= wall_x:
            raise ValueError(f"source must be a finite (x, y) point behind the wall (x > wall_x = {wall_x}), got {source!r}")
        self.gap, self.wall_x, self.wall_length = float(gap), float(wall_x), float(wall_length)
        self.source = (float(src[0]), float(src[1]))
        self.start_x, self.clearance = float(start_x), float(clearance)
        self._free_half = self.gap / 2  # the free half-opening, narrowed by r_s / 2 in configure
        self._through: NDArray[np.bool_] | None = None
        self._goal: tuple[Array, Array] | None = None  # (the positions array, its goal distances)

    def configure(self, config: SwarmConfig) -> SwarmConfig:
        from swarm_env.obstacles import Segment

        half = self.gap / 2
        walls = (
            Segment((self.wall_x, half), (self.wall_x, half + self.wall_length)),
            Segment((self.wall_x, -half), (self.wall_x, -half - self.wall_length)),
        )
        self._free_half = max(half - config.r_s / 2, 0.0)
        return config.replace(field="source", source=self.source, obstacles=tuple(config.obstacles) + walls)

    def initial_state(self, config: SwarmConfig, rng: np.random.Generator, k: int) -> tuple[Array, Array | None]:
        pos, vel = super().initial_state(config, rng, k)
        # centred at start_x, or farther back where a long swarm's front would come closer than r_s to the wall
        # (Case 2's 9 x 4 grid would start across it); Case 1's and 3's fronts stay 0.9 m or more before it
        front = pos[..., 0].max(axis=1)
        shift = np.minimum(self.start_x, self.wall_x - config.r_s - front)
        return pos + np.stack([shift, np.zeros_like(shift)], axis=-1)[:, None, :], vel

    def reset(self, core: Any, indices: NDArray[np.int64]) -> None:
        self._goal = None  # the goal distances of the last step's end state (reset swarms moved)
        self._through = _state(self._through, core, indices, False, np.bool_)  # type: ignore[arg-type,assignment]
        super().reset(core, indices)

    def origin(self) -> tuple[float, float]:
        """The opening's centre, (wall_x, 0): the situation entries' frame."""
        return (self.wall_x, 0.0)

    @property
    def through(self) -> NDArray[np.bool_] | None:
        """Which robots are through the opening, (batch, robots), as of the last step (a copy; None
        before the first reset)."""
        return None if self._through is None else self._through.copy()

    def goal_distance(self, positions: Array, through: NDArray[np.bool_]) -> Array:
        """Each robot's distance to its goal d_i (m), (batch, robots): see the class docstring."""
        x, y = positions[..., 0], positions[..., 1]
        to_opening = np.hypot(x - self.wall_x, np.maximum(np.abs(y) - self._free_half, 0.0)) + self.clearance
        went_round = (x > self.wall_x) * (2.0 * self.wall_length)
        return np.where(through, np.maximum(self.wall_x + self.clearance - x, 0.0), to_opening + went_round)

    def _crossings(self, prev: Array, pos: Array) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Robots that crossed x = wall_x forwards through the opening, and those that crossed back."""
        before, after = prev[..., 0] <= self.wall_x, pos[..., 0] > self.wall_x
        forward = before & after
        dx = np.where(forward, pos[..., 0] - prev[..., 0], 1.0)
        y_cross = prev[..., 1] + (pos[..., 1] - prev[..., 1]) * (self.wall_x - prev[..., 0]) / dx
        return forward & (np.abs(y_cross) < self.gap / 2), ~before & ~after

    def update(self, ctx: StepContext) -> None:
        core = ctx.core
        if self._through is None or self._through.shape != core.positions.shape[:2]:
            self.reset(core, np.arange(core.batch_size))
        assert self._through is not None
        old = self._through
        through_now, back = self._crossings(ctx.prev_positions, core.positions)
        self._through = (old | through_now) & ~back
        before = self._goal
        if before is None or before[0] is not ctx.prev_positions:  # not the state the last step ended in
            before = (ctx.prev_positions, self.goal_distance(ctx.prev_positions, old))
        self._goal = (core.positions, self.goal_distance(core.positions, self._through))
        self._step_progress = before[1] - self._goal[1]
        self._count_success(core)

    def passed(self, positions: Array) -> NDArray[np.bool_]:
        """Which robots have passed (through the opening and ``clearance`` behind the wall), (batch, robots)."""
        assert self._through is not None
        return self._through & (positions[..., 0] >= self.wall_x + self.clearance)

    def robot_success(self, core: Any) -> NDArray[np.bool_]:
        return self.passed(core.positions) & ~fragmented(core)[:, None]  # type: ignore[no-any-return]

    def reward(self, ctx: StepContext) -> Array:
        return field_following_reward(ctx, self.reward_weights, self._step_progress, self._success_change, self._split_change)

    def terminated(self, ctx: StepContext) -> NDArray[np.bool_]:
        assert self._counted is not None
        return np.asarray(self._counted.all(axis=1))

    def info(self, ctx: StepContext) -> dict[str, NDArray[Any]]:
        core = ctx.core
        pos = core.positions
        assert self._through is not None and self._counted is not None
        return {
            "fragmented": fragmented(core),
            "success": self._counted.mean(axis=1),
            "passed": self.passed(pos).mean(axis=1),
            "through": self._through.mean(axis=1),
            "max_extent": (pos.max(axis=1) - pos.min(axis=1)).max(axis=1),
        }

    def spec(self) -> dict[str, Any]:
        out = super().spec()
        out.pop("track", None)  # the field tracking of FieldTask is not this task's success
        return out
