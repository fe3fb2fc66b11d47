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
from swarm_env.fields import SourceField
from swarm_env.tasks.base import StepContext, Task
from swarm_env.tasks.forcing import _positive_array, forcing_field

__all__ = [
    "FieldTask",
    "PeriodicTask",
    "RewardWeights",
    "SourceTask",
    "field_climb",
    "field_following_reward",
    "forcing_field",
    "fragmented",
    "free_step",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the field-following reward (see :func:`field_following_reward`).

    Attributes:
        progress: weight of the step's climb of the field (or, in the gap task, of its progress
            towards the goal), in units of what the base model's free speed k_P / eta covers in one
            step. A difference of a potential: no place pays for standing still or for going back
            and forth, and an episode's progress is where it ended minus where it started. A quarter by
            default, so that rushing ahead at full force (eight free speeds) earns less per step than a
            torn swarm loses (fragmentation and isolation).
        cohesion: weight of -min(mean over neighbours ((||x_ij|| - r_c) / r_c)^2, 1).
        isolation: weight of -1 for a robot with no neighbour within r_v.
        fragmentation: weight of -1 for every robot of a swarm whose r_v neighbour graph is split.
        torn: - ``torn`` for every robot when the swarm's graph splits, + when it reconnects: a
            potential difference (an episode pays it once if it ends split, nothing for a split it
            mends), felt at once however far the discounting reaches, unlike the per-step term (off by default).
        success: + ``success`` when a robot starts to count towards the task's success (it passed
            the gap, reached the source, tracks the field, in a connected swarm), - when it stops (the
            swarm tears, the robot goes back): a potential difference, so an episode's sum of it is
            ``success`` times its final success. The largest term by design: the return ranks
            controllers as their success does, the other terms shape the way there.
        collision: weight of -(number of robots closer than r_s).
        control: weight of -(||u_i|| / action_scale)^2.
        team: the share (in [0, 1]) of the progress and success terms each robot gets as the swarm's
            mean rather than as its own. 1 makes them team rewards (a robot that rushes ahead alone
            gains its swarm's share of its progress, not all of it); 0 makes them each robot's own (a
            robot stuck at a wall's corner sees its own lack of progress undiluted by the others').
            Team rewards by default: with one policy shared by every robot, a robot's own share
            rewards what gains it progress at the others' cost (pressing into the queue, running
            ahead of its followers), and PPO started from the convoy drifted from it with 0.5. The
            episode's return (a mean over robots) is the same for any ``team``.
    """

    progress: float = 0.25
    cohesion: float = 0.5
    isolation: float = 1.0
    fragmentation: float = 2.0
    torn: float = 0.0
    success: float = 10000.0
    collision: float = 10.0
    control: float = 0.0
    team: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"reward.{f.name} must be a real number, got {type(v).__name__} {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"reward.{f.name} must be finite, got {v!r}")
        if not 0.0 <= self.team <= 1.0:
            raise ValueError(f"reward.team must be in [0, 1] (the share of the team reward), got {self.team!r}")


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


def free_step(config: SwarmConfig) -> float:
    """How far the base model's free speed k_P / eta carries a robot in one control period (m): the
    unit of the progress reward."""
    return config.T_c * max(config.k_P / config.eta, 1e-9)


def field_climb(ctx: StepContext) -> Array:
    """Each robot's climb of the field in the step, c(x', t) - c(x, t) at the step's start time t,
    over the field's :meth:`~swarm_env.fields.AttractantField.gradient_scale`: a length (m),
    (batch, robots). For a static field it is a difference of a potential, so it sums to
    c(end) - c(start) over an episode whatever the path."""
    core = ctx.core
    return core.field.climb(ctx.prev_positions, core.positions, core.time - core.config.T_c)  # type: ignore[no-any-return]


def _shared(term: Array, team: float) -> Array:
    """(1 - team) * each robot's own term + team * its swarm's mean, (batch, robots)."""
    if team == 0.0:
        return term
    mean = term.mean(axis=1, keepdims=True)
    return mean if team == 1.0 else (1.0 - team) * term + team * mean  # type: ignore[no-any-return]


def field_following_reward(
    ctx: StepContext,
    w: RewardWeights,
    progress: Array | None = None,
    success_change: Array | None = None,
    split_change: NDArray[Any] | None = None,
) -> Array:
    """Per-robot reward (batch, robots):

    r_i = w.progress      * <p>_i / (T_c k_P / eta)   (p_i: ``progress``, by default the field climb
                                                        :func:`field_climb`, in metres; <.>_i: shared
                                                        with the swarm by ``w.team``, see below)
        - w.cohesion      * min(mean_{j in N_i} ((||x_ij|| - r_c) / r_c)^2, 1)
        - w.isolation     * [robot i has no neighbour within r_v]
        - w.fragmentation * [the swarm's r_v neighbour graph is split]
        - w.torn          * ([split after the step] - [split before it])               (``split_change``, (batch,))
        + w.success       * <[i counts towards success after the step] - [before it]>_i   (``success_change``)

    with <x>_i = (1 - w.team) x_i + w.team mean_j x_j (the swarm's mean by default, team 1).
        - w.collision     * #{j : ||x_ij|| < r_s - 1e-8}                  (COLLISION_TOL: round-off is no collision)
        - w.control       * (||u_i|| / action_scale)^2                         (u_i applied)

    The progress term is a potential difference, unclipped (clipping it would let a policy earn
    by chattering across a clip); the other terms are bounded per step, and tearing the swarm apart
    costs more per step than the base model's free speed earns.
    """
    core = ctx.core
    cfg = core.config
    r = np.zeros(core.positions.shape[:2])
    if w.progress:
        climb = field_climb(ctx) if progress is None else progress
        r += (w.progress / free_step(cfg)) * _shared(climb, w.team)
    count, dev, close = _neighbour_terms(core)
    if w.cohesion:
        r -= w.cohesion * np.minimum(np.where(count > 0, dev / np.maximum(count, 1), 0.0), 1.0)
    if w.isolation:
        r -= w.isolation * (count == 0)
    if w.fragmentation:
        r -= w.fragmentation * fragmented(core)[:, None]
    if w.torn and split_change is not None:
        r -= w.torn * np.asarray(split_change, dtype=np.float64)[:, None]
    if w.success and success_change is not None:
        r += w.success * _shared(success_change, w.team)
    if w.collision:
        r -= w.collision * close
    if w.control:
        r -= w.control * np.einsum("bni,bni->bn", ctx.u_applied, ctx.u_applied) / ctx.action_scale**2
    return r


def _state(old: Array | None, core: Any, indices: NDArray[np.int64], fill: Any = 0.0, dtype: Any = np.float64) -> Array:
    """A per-robot episode accumulator of the batch, (batch, robots), reset to ``fill`` at ``indices``
    (a new array if the batch's shape changed)."""
    shape = (core.batch_size, core.n_robots)
    if old is None or old.shape != shape:
        return np.full(shape, fill, dtype=dtype)
    old[indices] = fill
    return old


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
    per axis; infinite if ``u_max=None``). With ``observe_control=True`` three entries follow
    (:data:`~swarm_env.tasks.base.CONTROL_OBS_LABELS`): log10 of the filter's gamma (clipped to
    [-3, 3], 0 without the filter), 1 behind the filter, 1 under the paper condition.

    ## Reward
    Per robot, weights from ``reward`` (:class:`RewardWeights`), see :func:`field_following_reward`:

    | term          | value per step                                                           | default weight |
    |---------------|--------------------------------------------------------------------------|----------------|
    | progress      | field climb c(x') - c(x) at fixed t, over the field's gradient scale, in free-speed steps | 0.25 |
    | cohesion      | - min(mean over neighbours ((‖x_ij‖ - r_c) / r_c)^2, 1)                    | 0.5            |
    | isolation     | - 1 if no neighbour within r_v                                           | 1              |
    | fragmentation | - 1 if the swarm's r_v neighbour graph is split                          | 2              |
    | torn          | - 1 when the swarm's graph splits, + 1 when it reconnects (a potential)          | 0     |
    | success       | + 1 when a robot starts to count towards success, - 1 when it stops (a potential) | 10000 |
    | collision     | - number of robots closer than r_s                                       | 10             |
    | control       | - (‖u_i‖ / action_scale)^2                                                | 0              |

    ## Success, termination, info
    A robot *tracks* the field if its climb over the episode so far is at least ``track`` times what
    climbing straight up the gradient at the free speed k_P / eta would have given at the points it
    passed (the sum over steps of ‖grad c(x_i, t)‖ T_c k_P / eta, over the gradient scale).
    ``success`` is the fraction of robots that track, or 0 while the swarm's r_v neighbour graph is
    split; standing still (climb 0) and chattering (climb ~0) do not track. Without a field
    (``field="none"``: nothing to climb) success is only "connected". No termination (front ends truncate). Info per swarm:
    ``success``, ``tracking`` (the fraction that tracks, connected or not), ``fragmented``,
    ``max_extent`` (largest of l_x, l_y, m).

    Args:
        reward: :class:`RewardWeights` (default weights above).
        track: fraction of the free-speed climb a tracking robot achieves (in (0, 1], default 0.5).
        observe_control: append the filter's gamma and condition to the observation.
    """

    name: ClassVar[str] = "field"

    def __init__(self, reward: RewardWeights | None = None, track: float = 0.5, observe_control: bool = False) -> None:
        reward = RewardWeights() if reward is None else reward
        if not isinstance(reward, RewardWeights):
            raise TypeError(f"reward must be a RewardWeights, got {type(reward).__name__}")
        self.reward_weights = reward
        if isinstance(track, bool) or not isinstance(track, numbers.Real) or not (0 < track <= 1):
            raise ValueError(f"track must be a number in (0, 1], got {track!r}")
        self.track: float = float(track)
        if not isinstance(observe_control, bool):
            raise TypeError(f"observe_control must be a bool, got {observe_control!r}")
        self.observe_control = observe_control
        self._climbed: Array | None = None
        self._possible: Array | None = None
        self._step_progress: Array | None = None
        self._counted: NDArray[np.bool_] | None = None
        self._success_change: Array | None = None
        self._split: NDArray[np.bool_] | None = None
        self._split_change: Array | None = None

    def reset(self, core: Any, indices: NDArray[np.int64]) -> None:
        self._climbed = _state(self._climbed, core, indices)
        self._possible = _state(self._possible, core, indices)
        counted = self.robot_success(core)
        if self._counted is None or self._counted.shape != counted.shape:
            self._counted = counted.copy()
        self._counted[indices] = counted[indices]
        split = fragmented(core)
        if self._split is None or self._split.shape != split.shape:
            self._split = split.copy()
        self._split[indices] = split[indices]

    def robot_success(self, core: Any) -> NDArray[np.bool_]:
        """Which robots count towards the success, (batch, robots): here, those that track the field
        (all of them under ``field="none"``, where there is nothing to climb), in a connected swarm."""
        from swarm_env.fields import NoField

        counts = self.tracking() | np.bool_(isinstance(core.field, NoField))
        return counts & ~fragmented(core)[:, None]  # type: ignore[no-any-return]

    def _count_success(self, core: Any) -> None:
        """The step's change of :meth:`robot_success` (the ``success`` reward term); call after the
        task's own state is updated."""
        assert self._counted is not None and self._split is not None
        counted = self.robot_success(core)
        self._success_change = counted.astype(np.float64) - self._counted
        self._counted = counted
        split = fragmented(core)
        self._split_change = split.astype(np.float64) - self._split
        self._split = split.copy()

    def update(self, ctx: StepContext) -> None:
        core = ctx.core
        if self._climbed is None or self._possible is None or self._climbed.shape != core.positions.shape[:2]:
            self.reset(core, np.arange(core.batch_size))
        assert self._climbed is not None and self._possible is not None
        self._step_progress = climb = field_climb(ctx)
        self._climbed += climb
        field, t = core.field, core.time - core.config.T_c
        g = field.gradient(ctx.prev_positions, t)
        scale = np.asarray(field.gradient_scale(), dtype=np.float64)
        scale = scale[:, None] if scale.ndim == 1 else scale
        self._possible += np.sqrt(np.einsum("bni,bni->bn", g, g)) / scale * free_step(core.config)
        self._count_success(core)

    def tracking(self) -> NDArray[np.bool_]:
        """Which robots track the field so far, (batch, robots) bool (see the class docstring)."""
        assert self._climbed is not None and self._possible is not None
        return (self._possible > 0) & (self._climbed >= self.track * self._possible)

    def reward(self, ctx: StepContext) -> Array:
        return field_following_reward(ctx, self.reward_weights, self._step_progress, self._success_change, self._split_change)

    def info(self, ctx: StepContext) -> dict[str, NDArray[Any]]:
        pos = ctx.core.positions
        assert self._counted is not None
        return {
            "fragmented": fragmented(ctx.core),
            "success": self._counted.mean(axis=1),
            "tracking": self.tracking().mean(axis=1),
            "max_extent": (pos.max(axis=1) - pos.min(axis=1)).max(axis=1),
        }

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
        reward: :class:`RewardWeights`. track, observe_control: as :class:`FieldTask`.

    Success: the fraction of robots that track the field's motion (:class:`FieldTask`), connected.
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
        track: float = 0.5,
        observe_control: bool = False,
    ) -> None:
        super().__init__(reward, track, observe_control)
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
    Observation and reward as in :class:`FieldTask` (the progress is the step's approach to the source).

    Success: the fraction of robots within ``reach`` of the source, or 0 while the swarm's r_v
    neighbour graph is split (info ``reached``: the fraction within reach, connected or not).

    Args:
        source: (x, y) of the source (default ``config.source``).
        reward: :class:`RewardWeights`.
        reach: distance from the source (m, > 0) within which a robot has arrived (default 3:
            Case 1's 20 robots packed at r_c around the source fit within about 2.5 m).
        observe_control: append the filter's gamma and condition to the observation.
    """

    name: ClassVar[str] = "source"

    def __init__(
        self,
        source: ArrayLike | None = None,
        reward: RewardWeights | None = None,
        reach: float = 3.0,
        observe_control: bool = False,
    ) -> None:
        super().__init__(reward, observe_control=observe_control)
        if isinstance(reach, bool) or not isinstance(reach, numbers.Real) or not (math.isfinite(reach) and reach > 0):
            raise ValueError(f"reach must be a number > 0 (m), got {reach!r}")
        self.reach: float = float(reach)
        if source is not None:
            try:
                src = np.asarray(source, dtype=np.float64)
            except (TypeError, ValueError):
                raise TypeError(f"source must be an (x, y) point, got {source!r}") from None
            if src.shape != (2,) or not np.all(np.isfinite(src)):
                raise ValueError(f"source must be a finite (x, y) point, got {source!r}")
            source = (float(src[0]), float(src[1]))
        self.source: tuple[float, float] | None = source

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

    def reached(self, core: Any) -> NDArray[np.bool_]:
        """Which robots are within ``reach`` of the source, (batch, robots)."""
        distance = -core.field.value(core.positions, core.time)  # c = -||x - source||
        return distance <= self.reach  # type: ignore[no-any-return]

    def robot_success(self, core: Any) -> NDArray[np.bool_]:
        return self.reached(core) & ~fragmented(core)[:, None]

    def info(self, ctx: StepContext) -> dict[str, NDArray[Any]]:
        out = super().info(ctx)
        out["reached"] = self.reached(ctx.core).mean(axis=1)
        return out
