"""Attractant fields c(x, t) that guide the swarm through f_P (eq. 5).

A field is a plain object with two methods, both batched:

* ``value(positions, t)`` -> c, shape ``positions.shape[:-1]``;
* ``gradient(positions, t)`` -> grad c with respect to position, shape ``positions.shape``.

``positions`` has shape ``(batch, robots, 2)`` and ``t`` shape ``(batch,)`` (one clock per swarm).
Subclass :class:`AttractantField` (or just duck-type it) to write your own.
Field parameters may be scalars or arrays of shape ``(batch,)``, which is how the
frequency-response sweep runs many forcing periods in one batched simulation.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["AttractantField", "NoField", "PeriodicField", "SourceField", "make_field", "unit_gradient"]


def _per_swarm(value: ArrayLike, name: str, *, positive: bool = True) -> NDArray[np.float64]:
    """Validate a scalar-or-(batch,) field parameter and return it as float64."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim > 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array (one value per swarm), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return arr


def _column(param: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Broadcast a scalar-or-(batch,) parameter against positions of shape (batch, robots)."""
    return param[..., None] if param.ndim == 1 else param


def unit_gradient(
    field: object, positions: NDArray[np.float64], t: NDArray[np.float64], normalize: bool = True
) -> NDArray[np.float64]:
    """grad c / ||grad c|| of any field object (exactly 0 where grad c = 0), or grad c if not ``normalize``.

    Works for duck-typed fields that define only ``value`` and ``gradient``.
    """
    fast = getattr(field, "unit_gradient", None)
    if fast is not None:  # a field that computes its own direction (the periodic field: one component)
        return np.asarray(fast(positions, t, normalize), dtype=np.float64)
    g = np.asarray(field.gradient(positions, t), dtype=np.float64)  # type: ignore[attr-defined]
    if g.shape != positions.shape:
        raise ValueError(f"{type(field).__name__}.gradient returned shape {g.shape}, expected {positions.shape}")
    if not normalize:
        return g
    norm = np.sqrt(np.einsum("...i,...i->...", g, g))
    out = np.zeros_like(g)
    np.divide(g, norm[..., None], out=out, where=(norm > 1e-300)[..., None])
    return out


class AttractantField(ABC):
    """Base class for attractant fields c(x, t). See the module docstring for the contract."""

    @abstractmethod
    def value(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """c(x, t) at every robot, shape ``positions.shape[:-1]``."""

    @abstractmethod
    def gradient(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """grad_x c(x, t) at every robot, shape ``positions.shape``."""

    def climb(self, before: NDArray[np.float64], after: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """(c(after, t) - c(before, t)) / :meth:`gradient_scale`, shape ``after.shape[:-1]``: how far a
        move climbs the field at time t, as a length."""
        scale = np.asarray(self.gradient_scale(), dtype=np.float64)
        scale = scale[:, None] if scale.ndim == 1 and after.ndim == 3 else scale
        return (self.value(after, t) - self.value(before, t)) / scale  # type: ignore[no-any-return]

    def gradient_scale(self) -> Any:
        """A typical size of ||grad c|| (a constant, or one per swarm): the task rewards measure a step's
        climb c(x') - c(x) in units of it, so that the climb is a length (1 for a field that grows one
        unit per metre). Override it for a field of your own whose gradient is far from 1."""
        return 1.0

    def direction(self, positions: NDArray[np.float64], t: NDArray[np.float64], *, normalize: bool = True) -> NDArray[np.float64]:
        """grad c / ||grad c|| (eq. 5), and exactly 0 where the gradient vanishes (never NaN).

        With ``normalize=False`` the raw gradient is returned (the un-normalised reading of eq. 5).
        """
        return unit_gradient(self, positions, t, normalize)

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({params})"


class NoField(AttractantField):
    """c = 0 everywhere: no attractant term (f_P = 0)."""

    def value(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.zeros(positions.shape[:-1])

    def gradient(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.zeros_like(positions)


class PeriodicField(AttractantField):
    """The paper's periodic field (eq. 19): c(x, t) = A cos(2 pi x / lambda) sin(2 pi t / T_f).

    Args:
        amplitude: A (Table 1: 0.01). Scalar or one value per swarm.
        wavelength: lambda in metres (Table 1: 32). Scalar or one value per swarm.
        period: T_f in seconds, the forcing period. Scalar or one value per swarm.
        axis: 0 (x, as in the paper) or 1 (y): the coordinate the field varies along.
        phase: phase offset of the time factor, in radians (0 as in the paper).

    Because eq. (5) normalises the gradient, A drops out of f_P in the literal reading: f_P is
    +-k_P along x, with the sign of -sin(2 pi x / lambda) sin(2 pi t / T_f).
    """

    def __init__(
        self,
        amplitude: ArrayLike = 0.01,
        wavelength: ArrayLike = 32.0,
        period: ArrayLike = 8.0,
        axis: int = 0,
        phase: ArrayLike = 0.0,
    ) -> None:
        self.amplitude = _per_swarm(amplitude, "amplitude")
        self.wavelength = _per_swarm(wavelength, "wavelength")
        self.period = _per_swarm(period, "period")
        self.phase = _per_swarm(phase, "phase", positive=False)
        if axis not in (0, 1):
            raise ValueError(f"axis must be 0 (x) or 1 (y), got {axis!r}")
        self.axis = axis

    def gradient_scale(self) -> Any:
        """The largest ||grad c|| of eq. (19): 2 pi A / lambda (per swarm where A or lambda are)."""
        return 2.0 * np.pi * np.asarray(self.amplitude) / np.asarray(self.wavelength)

    def _time_factor(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=np.float64)
        return np.sin(2.0 * np.pi * t / self.period + self.phase)[..., None]

    def value(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        k = 2.0 * np.pi / _column(self.wavelength, t)
        return _column(self.amplitude, t) * np.cos(k * positions[..., self.axis]) * self._time_factor(t)

    def _along(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The gradient's only non-zero component, d c / d x_axis, shape ``positions.shape[:-1]``."""
        k = 2.0 * np.pi / _column(self.wavelength, t)
        return -_column(self.amplitude, t) * k * np.sin(k * positions[..., self.axis]) * self._time_factor(t)  # type: ignore[no-any-return]

    def gradient(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros_like(positions)
        out[..., self.axis] = self._along(positions, t)
        return out

    def unit_gradient(
        self, positions: NDArray[np.float64], t: NDArray[np.float64], normalize: bool = True
    ) -> NDArray[np.float64]:
        """:func:`unit_gradient` of this field without its (batch, robots, 2) temporaries: the gradient has
        one non-zero component g, so the direction is g / sqrt(g g) on that axis (the same operations on
        the same numbers as the generic path, so the same bits) and 0 on the other."""
        from swarm_env import _accel

        pos = np.asarray(positions)
        if normalize and _accel.HAVE_NUMBA and pos.ndim == 3:
            pos = np.ascontiguousarray(pos, dtype=np.float64)  # float32 positions: a float64 direction, as before
            # one pass, no temporaries, the parameters' arithmetic per swarm in the kernel too. Its sin
            # (libm) and numpy's may differ in the last bit, which moves g by an ulp but not its sign:
            # g / sqrt(g g) is +-1 or 0 either way, the same bits; only where g g is subnormal (|g| below
            # 1.5e-154, amplitudes under ~1e-150) do the last bits of g show, and there the two sines
            # agree on the machines we test on (tested), which numpy does not promise
            bsz = pos.shape[0]
            t_arr = np.ascontiguousarray(t, dtype=np.float64)
            params = [
                np.ascontiguousarray(p, dtype=np.float64).reshape(-1)
                for p in (self.amplitude, self.wavelength, self.period, self.phase)
            ]
            if t_arr.shape == (bsz,) and all(p.shape[0] in (1, bsz) for p in params):  # else numpy says why not
                amplitude, wavelength, period, phase = params
                return _accel.periodic_direction(pos, self.axis, amplitude, wavelength, period, phase, t_arr)
        g = self._along(positions, t)
        out = np.zeros_like(positions)
        if not normalize:
            out[..., self.axis] = g
            return out
        norm = np.sqrt(g * g)
        np.divide(g, norm, out=out[..., self.axis], where=norm > 1e-300)
        return out


class SourceField(AttractantField):
    """A static source the swarm climbs towards (e.g. an odour source).

    c(x) = -||x - source||: the concentration falls off linearly with distance, so the normalised
    gradient points at the source from everywhere (no underflow far away, unlike a Gaussian plume)
    and vanishes only at the source itself, where f_P = 0.
    """

    def __init__(self, source: ArrayLike = (10.0, 0.0)) -> None:
        src = np.asarray(source, dtype=np.float64)
        if src.shape[-1:] != (2,) or src.ndim > 2 or not np.all(np.isfinite(src)):
            raise ValueError(f"source must be a finite (2,) point or (batch, 2) array, got {source!r}")
        self.source = src

    def _offset(self, positions: NDArray[np.float64]) -> NDArray[np.float64]:
        src = self.source[:, None, :] if self.source.ndim == 2 else self.source
        return positions - src

    def value(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        d = self._offset(positions)
        return -np.sqrt(np.einsum("...i,...i->...", d, d))

    def gradient(self, positions: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        d = self._offset(positions)
        norm = np.sqrt(np.einsum("...i,...i->...", d, d))
        out = np.zeros_like(d)
        np.divide(-d, norm[..., None], out=out, where=(norm > 0)[..., None])
        return out


FIELD_NAMES = ("none", "periodic", "source")


def make_field(spec: Any, **params: Any) -> AttractantField:
    """Build a field from a name ("none", "periodic", "source") or return a field object as is."""
    if isinstance(spec, AttractantField):
        return spec
    if hasattr(spec, "gradient") and hasattr(spec, "value"):
        return spec  # duck-typed user field
    if spec == "none" or spec is None:
        return NoField()
    if spec == "periodic":
        return PeriodicField(**params)
    if spec == "source":
        return SourceField(**params)
    raise ValueError(f"field must be one of {FIELD_NAMES} or an AttractantField, got {spec!r}")
