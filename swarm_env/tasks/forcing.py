"""The periodic forcing of eq. (19) with some of its parameters replaced: the field the frequency
response is measured under (the sweep, the evaluator, the periodic task)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm_env.config import SwarmConfig
from swarm_env.fields import PeriodicField

__all__ = ["forcing_field"]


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
