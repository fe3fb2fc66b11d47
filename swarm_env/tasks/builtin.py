"""Built-in tasks: follow the attractant field while keeping formation (the paper's setting)."""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.config import SwarmConfig
from swarm_env.core import COLLISION_TOL
from swarm_env.fields import PeriodicField, SourceField
from swarm_env.tasks.base import StepContext, Task

__all__ = [
    "FieldTask",
    "GapTask",
    "PeriodicTask",
    "RewardWeights",
    "SourceTask",
    "field_following_reward",
    "forcing_field",
    "fragmented",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the field-following reward (see :func:`field_following_reward`). Every term is bounded.

    Attributes:
        progress: weight of the speed along the observed field direction, in units of the base
            model's free speed k_P / eta and clipped to [-1, 1] (going faster earns nothing).
        cohesion: weight of -min(mean over neighbours ((||x_ij|| - r_c) / r_c)^2, 1).
        isolation: weight of -1 for a robot with no neighbour within r_v.
        fragmentation: weight of -1 for every robot of a swarm whose r_v neighbour graph is split.
        collision: weight of -(number of robots closer than r_s).
        control: weight of -(||u_i|| / action_scale)^2.
    """

    progress: float = 1.0
    cohesion: float = 0.5
    isolation: float = 1.0
    fragmentation: float = 2.0
    collision: float = 10.0
    control: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"reward.{f.name} must be a real number, got {type(v).__name__} {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"reward.{f.name} must be finite, got {v!r}")


def fragmented(core: Any) -> NDArray[np.bool_]:
    """Which swarms' r_v neighbour graphs have more than one connected component, (batch,)."""
    cache = core.cache
    if cache.components is None:
        if core.sparse:
            from swarm_env.neighbours import components_sparse

            cache.components = components_sparse(core, core.config.r_v)
        elif core.use_numba:
            from swarm_env.kernels import jit
            from swarm_env.kernels.neighbourhood import component_kernels

            out = np.empty(core.batch_size, dtype=np.int64)
            kernel = jit.pick(component_kernels(), core.batch_size * core.n_robots)
            kernel(core.geometry.dist, float(core.config.r_v), out)
            cache.components = out
        else:
            from swarm_env.metrics import connected_components

            cache.components = connected_components(core.geometry.dist, core.config.r_v)
    return cache.components > 1  # type: ignore[no-any-return]


def _neighbour_terms(core: Any) -> tuple[Array, Array, Array]:
    """Per robot (batch, robots): neighbours within r_v, sum of ((||x_ij|| - r_c) / r_c)^2 over them,
    and robots closer than r_s - COLLISION_TOL; from the dense geometry or, for large swarms, the
    neighbour list (the same terms, summed in another order: equal to round-off)."""
    cfg = core.config
    if not core.sparse and core.use_numba:  # one pass over the pairs (sums in index order: equal to round-off)
        from swarm_env.kernels import jit
        from swarm_env.kernels.neighbourhood import neighbour_term_kernels

        shape = (core.batch_size, core.n_robots)
        count, dev, close = np.empty(shape, dtype=np.int64), np.empty(shape), np.empty(shape, dtype=np.int64)
        kernel = jit.pick(neighbour_term_kernels(), core.batch_size * core.n_robots)
        kernel(core.geometry.dist, float(cfg.r_v), float(cfg.r_c), float(cfg.r_s - COLLISION_TOL), count, dev, close)
        return count, dev, close
    if not core.sparse:
        geom = core.geometry
        nb = geom.neighbours
        dev = np.where(nb, ((np.where(nb, geom.dist, cfg.r_c) - cfg.r_c) / cfg.r_c) ** 2, 0.0).sum(axis=-1)
        return nb.sum(axis=-1), dev, (geom.dist < cfg.r_s - COLLISION_TOL).sum(axis=-1)
    from swarm_env.neighbours import edges

    e = edges(core)
    size = core.batch_size * core.n_robots
    near = e.dist <= cfg.r_v
    count = np.bincount(e.src[near], minlength=size)
    dev = np.bincount(e.src[near], ((e.dist[near] - cfg.r_c) / cfg.r_c) ** 2, minlength=size)
    close = np.bincount(e.src[e.dist < cfg.r_s - COLLISION_TOL], minlength=size)
    shape = (core.batch_size, core.n_robots)
    return count.reshape(shape), dev.reshape(shape), close.reshape(shape)


def field_following_reward(ctx: StepContext, w: RewardWeights) -> Array:
    """Per-robot reward (batch, robots), every term bounded (so no term can be farmed):

    r_i = w.progress      * clip((x_i' - x_i) . e_i / (T_c v_free), -1, 1)   (e_i: the field direction the
                                                                             robot observed; v_free = k_P / eta)
        - w.cohesion      * min(mean_{j in N_i} ((||x_ij|| - r_c) / r_c)^2, 1)
        - w.isolation     * [robot i has no neighbour within r_v]
        - w.fragmentation * [the swarm's r_v neighbour graph is split]
        - w.collision     * #{j : ||x_ij|| < r_s - 1e-8}                  (COLLISION_TOL: round-off is no collision)
        - w.control       * (||u_i|| / action_scale)^2                         (u_i applied)

    Going faster than the base model earns nothing more, and tearing the swarm apart costs more
    than any progress can earn.
    """
    core = ctx.core
    cfg = core.config
    r = np.zeros(core.positions.shape[:2])
    if w.progress:
        v_free = max(cfg.k_P / cfg.eta, 1e-9)
        along = np.einsum("bni,bni->bn", core.positions - ctx.prev_positions, ctx.prev_direction) / (cfg.T_c * v_free)
        r += w.progress * np.clip(along, -1.0, 1.0)
    count, dev, close = _neighbour_terms(core)
    if w.cohesion:
        r -= w.cohesion * np.minimum(np.where(count > 0, dev / np.maximum(count, 1), 0.0), 1.0)
    if w.isolation:
        r -= w.isolation * (count == 0)
    if w.fragmentation:
        r -= w.fragmentation * fragmented(core)[:, None]
    if w.collision:
        r -= w.collision * close
    if w.control:
        r -= w.control * np.einsum("bni,bni->bn", ctx.u_applied, ctx.u_applied) / ctx.action_scale**2
    return r


def _positive_array(value: Any, name: str) -> NDArray[np.float64] | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number > 0 or one per swarm, got {value!r}") from None
    if arr.ndim > 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be finite and > 0, a scalar or one value per swarm, got {value!r}")
    return arr


def forcing_field(
    config: SwarmConfig, period: ArrayLike | None = None, amplitude: ArrayLike | None = None, wavelength: ArrayLike | None = None
) -> PeriodicField:
    """The periodic field (19) of the configuration with some parameters replaced.

    Amplitude, wavelength, period, axis and phase come from ``config`` (``config.A``,
    ``config.wavelength`` and ``config.field_period`` for ``field="periodic"``, or the attributes of a
    :class:`~swarm_env.fields.PeriodicField` object); ``period`` (one per swarm, e.g. in the
    frequency sweep), ``amplitude`` and ``wavelength`` replace them. Any other field is an error:
    the frequency response is defined for the forcing of eq. (19).
    """
    base = config.make_field()
    if not isinstance(base, PeriodicField):
        raise ValueError(
            f"the periodic field (19) is needed here, but the configuration has field={config.field!r}: use "
            "field='periodic' (amplitude A, wavelength lambda, period field_period) or a PeriodicField object"
        )
    return PeriodicField(
        base.amplitude if amplitude is None else amplitude,
        base.wavelength if wavelength is None else wavelength,
        period=base.period if period is None else np.asarray(period, dtype=np.float64),
        axis=base.axis,
        phase=base.phase,
    )


class FieldTask(Task):
    """Follow whatever attractant field the configuration has, keeping formation.

    ## Observation
    Each robot's local observation (:func:`swarm_env.tasks.observations.local_observations`),
    4 + 5K + 3 entries (47 for K = 8):

    | index          | meaning                                                   | min        | max       |
    |----------------|-----------------------------------------------------------|------------|-----------|
    | 0, 1           | own velocity v_x, v_y (m/s)                               | -v_max     | v_max     |
    | 2, 3           | field direction grad c / ‖grad c‖ (0 where grad c = 0)     | -1         | 1         |
    | 4+5k, 5+5k     | k-th nearest neighbour within r_v: x_j - x_i (m)          | -r_v       | r_v       |
    | 6+5k, 7+5k     | its relative velocity v_j - v_i (m/s)                     | -2 v_max   | 2 v_max   |
    | 8+5k           | 1 if slot k holds a neighbour, else 0 (slot all zeros)    | 0          | 1         |
    | 4+5K, 5+5K     | nearest obstacle point relative to the robot (m)          | -s_o       | s_o       |
    | 6+5K           | 1 if an obstacle is within s_o = max(d_o, r_v), else 0    | 0          | 1         |

    v_max = 1.01 u_max / eta (the box-bounded input keeps robots that start at rest below u_max / eta
    per axis; infinite if ``u_max=None``).

    ## Reward
    Per robot, weights from ``reward`` (:class:`RewardWeights`), see :func:`field_following_reward`;
    every term is bounded, so a policy cannot farm one:

    | term          | value per step                                                   | range   | default weight |
    |---------------|------------------------------------------------------------------|---------|----------------|
    | progress      | speed along the observed field direction / (k_P / eta), clipped   | [-1, 1] | 1              |
    | cohesion      | - min(mean over neighbours ((‖x_ij‖ - r_c) / r_c)^2, 1)            | [-1, 0] | 0.5            |
    | isolation     | - 1 if no neighbour within r_v                                   | {-1, 0} | 1              |
    | fragmentation | - 1 if the swarm's r_v neighbour graph is split                  | {-1, 0} | 2              |
    | collision     | - number of robots closer than r_s                               | <= 0    | 10             |
    | control       | - (‖u_i‖ / action_scale)^2                                        | <= 0    | 0              |

    ## Starting state, termination, info
    The configured layout perturbed by +-``init_noise``, at rest. No termination (front ends
    truncate). Info per swarm: ``fragmented`` (the r_v neighbour graph is split), ``success``
    (1 while it is not), ``max_extent`` (largest of l_x, l_y, m).

    Args:
        reward: :class:`RewardWeights` (default weights above).
    """

    name: ClassVar[str] = "field"

    def __init__(self, reward: RewardWeights | None = None) -> None:
        reward = RewardWeights() if reward is None else reward
        if not isinstance(reward, RewardWeights):
            raise TypeError(f"reward must be a RewardWeights, got {type(reward).__name__}")
        self.reward_weights = reward

    def reward(self, ctx: StepContext) -> Array:
        return field_following_reward(ctx, self.reward_weights)

    def info(self, ctx: StepContext) -> dict[str, NDArray[Any]]:
        split = fragmented(ctx.core)
        pos = ctx.core.positions
        extent = (pos.max(axis=1) - pos.min(axis=1)).max(axis=1)
        return {"fragmented": split, "success": (~split).astype(np.float64), "max_extent": extent}

    def spec(self) -> dict[str, Any]:
        out = super().spec()
        out["reward_weights"] = dataclasses.asdict(self.reward_weights)
        return out


class PeriodicTask(FieldTask):
    """The paper's setting: the periodic attractant field (19) c = A cos(2 pi x / lambda) sin(2 pi t / T_f)
    squeezes and stretches the swarm, which follows it while keeping formation (Cases 1-3:
    ``SwarmConfig.paper_case(k)``). Observation and reward as in :class:`FieldTask`.

    Args:
        period: T_f in seconds, a scalar or one per swarm (default ``config.field_period``).
        amplitude, wavelength: A and lambda (default ``config.A``, ``config.wavelength``).
        reward: :class:`RewardWeights`.

    The configuration's field must be ``"periodic"`` or a :class:`~swarm_env.fields.PeriodicField`
    (whose axis and phase are kept).
    """

    name: ClassVar[str] = "periodic"

    def __init__(
        self,
        period: ArrayLike | None = None,
        amplitude: ArrayLike | None = None,
        wavelength: ArrayLike | None = None,
        reward: RewardWeights | None = None,
    ) -> None:
        super().__init__(reward)
        self.period = _positive_array(period, "period")
        self.amplitude = _positive_array(amplitude, "amplitude")
        self.wavelength = _positive_array(wavelength, "wavelength")

    def configure(self, config: SwarmConfig) -> SwarmConfig:
        try:
            field = forcing_field(config, self.period, self.amplitude, self.wavelength)
        except ValueError as exc:
            raise ValueError(f"task 'periodic': {exc} (or task='field' for any field)") from None
        if self.period is None and self.amplitude is None and self.wavelength is None:
            return config
        return config.replace(field=field)


class SourceTask(FieldTask):
    """Climb a static field to its source: c(x) = -||x - source|| (the field direction points at it).
    Observation and reward as in :class:`FieldTask`.

    Args:
        source: (x, y) of the source (default ``config.source``).
        reward: :class:`RewardWeights`.
    """

    name: ClassVar[str] = "source"

    def __init__(self, source: ArrayLike | None = None, reward: RewardWeights | None = None) -> None:
        super().__init__(reward)
        if source is not None:
            try:
                src = np.asarray(source, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"source must be an (x, y) point, got {source!r}") from None
            if src.shape != (2,) or not np.all(np.isfinite(src)):
                raise ValueError(f"source must be a finite (x, y) point, got {source!r}")
            source = (float(src[0]), float(src[1]))
        self.source = source

    def configure(self, config: SwarmConfig) -> SwarmConfig:
        """A :class:`~swarm_env.fields.SourceField` object in the configuration is kept (with its own
        source points, possibly one per swarm) unless this task names a source; a field given by name
        is replaced by ``field="source"``; any other field object is an error."""
        if isinstance(config.field, SourceField):
            return config if self.source is None else config.replace(field="source", source=self.source)
        if not isinstance(config.field, str):
            raise ValueError(f"task 'source' sets the field to a source; the configuration has field={config.field!r}")
        source = config.source if self.source is None else self.source
        return config.replace(field="source", source=source)


class GapTask(FieldTask):
    """Pass a gap narrower than the swarm: the paper's motivation (deform to get through narrow spaces).

    Two wall segments on the line x = ``wall_x`` leave an opening of ``gap`` metres around y = 0
    (2 m by default: the 5 x 4 grid of Case 1 is 3 m wide, so it must reshape to pass); a source
    field behind the wall (at ``source``) draws the swarm through. The swarm starts centred at
    (``start_x``, 0). Robots keep r_s / 2 from the walls behind the CBF filter, so the free opening
    for robot centres is ``gap - r_s``.

    ## Observation
    As :class:`FieldTask` (the obstacle entries see the wall ends).

    ## Reward
    :func:`field_following_reward` with the source field (progress towards the source, cohesion,
    isolation, fragmentation, collisions, control), plus

    | term    | value                                                                   | default |
    |---------|-------------------------------------------------------------------------|---------|
    | passage | + ``pass_bonus`` when robot i crosses x = wall_x forwards, - when backwards | 5       |

    so passing is worth ``pass_bonus`` per robot, once (crossing back and forth earns nothing).

    ## Success, termination, info
    ``success`` = the fraction of robots past the wall (x > wall_x), or 0 while the swarm's r_v
    neighbour graph is split (a swarm that gets through by fragmenting has not passed). The episode
    terminates when every robot is past and the swarm is connected. Info per swarm: ``success``,
    ``passed`` (fraction past, fragmented or not), ``fragmented``, ``max_extent``.

    Args:
        gap: width of the opening (m, > 0). wall_x: x of the wall. wall_length: length of each wall
            segment (m). source: the source behind the wall. start_x: x of the swarm's start centre.
        pass_bonus: reward for a crossing. reward: :class:`RewardWeights`.
    """

    name: ClassVar[str] = "gap"

    def __init__(
        self,
        gap: float = 2.0,
        wall_x: float = 0.0,
        wall_length: float = 10.0,
        source: tuple[float, float] = (6.0, 0.0),
        start_x: float = -3.0,
        pass_bonus: float = 5.0,
        reward: RewardWeights | None = None,
    ) -> None:
        super().__init__(reward)
        for name, value in (("gap", gap), ("wall_length", wall_length)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0 (m), got {value!r}")
        for name, value in (("wall_x", wall_x), ("start_x", start_x), ("pass_bonus", pass_bonus)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if start_x >= wall_x:
            raise ValueError(f"start_x must be before the wall (start_x < wall_x = {wall_x}), got {start_x!r}")
        src = np.asarray(source, dtype=np.float64)
        if src.shape != (2,) or not np.all(np.isfinite(src)) or src[0] <= wall_x:
            raise ValueError(f"source must be a finite (x, y) point behind the wall (x > wall_x = {wall_x}), got {source!r}")
        self.gap, self.wall_x, self.wall_length = float(gap), float(wall_x), float(wall_length)
        self.source = (float(src[0]), float(src[1]))
        self.start_x, self.pass_bonus = float(start_x), float(pass_bonus)

    def configure(self, config: SwarmConfig) -> SwarmConfig:
        from swarm_env.obstacles import Segment

        half = self.gap / 2
        walls = (
            Segment((self.wall_x, half), (self.wall_x, half + self.wall_length)),
            Segment((self.wall_x, -half), (self.wall_x, -half - self.wall_length)),
        )
        return config.replace(field="source", source=self.source, obstacles=tuple(config.obstacles) + walls)

    def initial_state(self, config: SwarmConfig, rng: np.random.Generator, k: int) -> tuple[Array, Array | None]:
        pos, vel = super().initial_state(config, rng, k)
        return pos + np.array([self.start_x, 0.0]), vel

    def _past(self, positions: Array) -> NDArray[np.bool_]:
        return positions[..., 0] > self.wall_x

    def reward(self, ctx: StepContext) -> Array:
        crossed = self._past(ctx.core.positions).astype(np.float64) - self._past(ctx.prev_positions)
        return field_following_reward(ctx, self.reward_weights) + self.pass_bonus * crossed

    def terminated(self, ctx: StepContext) -> NDArray[np.bool_]:
        return self._past(ctx.core.positions).all(axis=1) & ~fragmented(ctx.core)

    def info(self, ctx: StepContext) -> dict[str, NDArray[Any]]:
        out = super().info(ctx)
        passed = self._past(ctx.core.positions).mean(axis=1)
        out["passed"] = passed
        out["success"] = np.where(out["fragmented"], 0.0, passed)
        return out
