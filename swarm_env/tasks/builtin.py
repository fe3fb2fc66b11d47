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
from swarm_env.fields import PeriodicField, SourceField
from swarm_env.tasks.base import StepContext, Task

__all__ = ["FieldTask", "PeriodicTask", "RewardWeights", "SourceTask", "field_following_reward", "forcing_field"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the field-following reward (see :func:`field_following_reward`).

    Attributes:
        progress: weight of the velocity along the attractant field direction (m/s).
        cohesion: weight of the penalty -(mean (||x_ij|| - r_c)^2 over neighbours), -1 if isolated.
        collision: weight of the penalty -(number of robots closer than r_s).
        control: weight of the penalty -(||u_i|| / u_scale)^2, u_scale = u_max (or k_F if unbounded).
    """

    progress: float = 1.0
    cohesion: float = 0.1
    collision: float = 10.0
    control: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real):
                raise TypeError(f"reward.{f.name} must be a real number, got {type(v).__name__} {v!r}")
            if not math.isfinite(v):
                raise ValueError(f"reward.{f.name} must be finite, got {v!r}")


def field_following_reward(ctx: StepContext, w: RewardWeights) -> Array:
    """Per-robot reward (batch, robots):

    r_i = w.progress  * (x_i' - x_i) . e_i / T_c            (velocity along the field direction e_i
                                                              the robot observed before the step)
        - w.cohesion  * mean_{j in N_i} (||x_ij|| - r_c)^2   (or 1 if robot i has no neighbour)
        - w.collision * #{j : ||x_ij|| < r_s}
        - w.control   * (||u_i|| / u_scale)^2                  (u_i applied; u_scale = u_max, or k_F if unbounded)
    """
    core = ctx.core
    cfg = core.config
    geom = core.geometry
    r = np.zeros(core.positions.shape[:2])
    if w.progress:
        r += w.progress * np.einsum("bni,bni->bn", core.positions - ctx.prev_positions, ctx.prev_direction) / cfg.T_c
    if w.cohesion:
        nb = geom.neighbours
        count = nb.sum(axis=-1)
        dev = np.where(nb, (np.where(nb, geom.dist, cfg.r_c) - cfg.r_c) ** 2, 0.0).sum(axis=-1)
        r -= w.cohesion * np.where(count > 0, dev / np.maximum(count, 1), 1.0)
    if w.collision:
        r -= w.collision * (geom.dist < cfg.r_s).sum(axis=-1)
    if w.control:
        scale = cfg.u_max if cfg.u_max is not None else cfg.k_F
        r -= w.control * np.einsum("bni,bni->bn", ctx.u_applied, ctx.u_applied) / scale**2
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
    Per robot, weights from ``reward`` (:class:`RewardWeights`), see :func:`field_following_reward`:

    | term       | value                                              | default weight |
    |------------|----------------------------------------------------|----------------|
    | progress   | + velocity along the observed field direction (m/s) | 1              |
    | cohesion   | - mean over neighbours (‖x_ij‖ - r_c)^2 (1 if alone) | 0.1            |
    | collision  | - number of robots closer than r_s                 | 10             |
    | control    | - (‖u_i‖ / u_max)^2                                | 0              |

    ## Starting state, termination, info
    The configured layout perturbed by +-``init_noise``, at rest. No termination (front ends
    truncate). No extra info.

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
