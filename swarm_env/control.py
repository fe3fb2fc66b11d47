"""The control spec: how a front end turns actions into the forces its robots receive.

Every front end (PettingZoo, Gymnasium, the SB3 VecEnvs, the evaluation, training) takes the same
keyword names for it, validated once here:

======================== =====================================================================
``gamma``                CBF parameter of the safety filter: ``None`` (no filter), a number > 0,
                         a :class:`GammaRange` (drawn log-uniformly per swarm episode, for training
                         across gamma), or (pipeline only) one value per swarm with NaN where a swarm
                         runs unfiltered
``condition``            the filter's CBF condition: ``"sampled"`` (exact under the zero-order hold,
                         the default) or ``"paper"`` (eq. 12 as written); or one per swarm
``backend``              the filter's QP backend: ``"exact"`` (closed form, numba) or ``"cvxpy"``
``action_scale``         newtons per unit of action (32 N by default)
``residual``             actions are corrections to the base model (one flag, or one per swarm)
``intervention_penalty`` subtracted times ||u_safe - u_nominal|| / action_scale from each
                         filtered robot's reward (0 by default)
``filter_options``       further keyword arguments of :class:`swarm_env.cbf.SafetyFilter`
======================== =====================================================================

``cbf_condition`` is the former name of ``condition``; it is accepted with a ``DeprecationWarning``
for one release (:func:`control_from_kwargs`).

>>> spec = ControlSpec(gamma=5.0)
>>> spec.filtered, spec.condition
(True, 'sampled')
>>> ControlSpec(gamma=-1.0)
Traceback (most recent call last):
...
ValueError: gamma must be a finite number > 0, or None for no filter, got -1.0
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BACKENDS",
    "CONDITIONS",
    "DEFAULT_ACTION_SCALE",
    "DEFAULT_CONDITION",
    "FILTER_OPTIONS",
    "ControlSpec",
    "GammaRange",
    "check_condition",
    "control_from_kwargs",
    "renamed",
    "take_former_name",
    "warn_deprecated",
]

#: The CBF conditions (see :mod:`swarm_env.cbf.constraints`).
CONDITIONS = ("paper", "sampled")

#: The CBF condition every front end uses unless told otherwise.
DEFAULT_CONDITION = "sampled"

#: The filter's QP backends.
BACKENDS = ("exact", "cvxpy")

#: Newtons per unit of action. The base model needs at most ~18 N in the paper's cases, so a policy's
#: [-1, 1] covers it with margin; a power of two makes ``reference_action * action_scale`` the base
#: model's input bit for bit.
DEFAULT_ACTION_SCALE = 32.0

#: Keyword arguments of :class:`swarm_env.cbf.SafetyFilter` that ``filter_options`` may hold.
FILTER_OPTIONS = frozenset({"actuator_box", "obstacle_distance", "relaxation_weight", "use_numba", "on_solver_failure"})

#: Former keyword names and what they are now.
RENAMED = {"cbf_condition": "condition"}


def check_condition(condition: Any, name: str = "condition") -> str:
    """``condition`` as one of :data:`CONDITIONS`, or ``ValueError`` naming ``name``."""
    if not isinstance(condition, str) or condition not in CONDITIONS:
        raise ValueError(
            f"{name} must be one of {CONDITIONS} ('paper': eq. 12; 'sampled': exact under the zero-order hold), got {condition!r}"
        )
    return condition


@dataclass(frozen=True)
class GammaRange:
    """A range of CBF gammas: each swarm episode runs behind the filter with its own gamma, drawn
    log-uniformly from [low, high] at the swarm's reset (``low == high``: that one value).

    A policy that trains across gamma can read its episode's gamma in the observation (tasks with
    ``observe_control``). Written ``"0.5:20"`` on the command line (:meth:`parse`).

    >>> GammaRange.parse("0.5:20")
    GammaRange(low=0.5, high=20.0)
    """

    low: float
    high: float

    def __post_init__(self) -> None:
        for name in ("low", "high"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and float(v) > 0):
                raise ValueError(f"GammaRange {name} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.low > self.high:
            raise ValueError(f"GammaRange needs low <= high, got low={self.low!r}, high={self.high!r}")

    @classmethod
    def parse(cls, text: str) -> GammaRange:
        """``"LOW:HIGH"`` as a range (``ValueError`` naming the format otherwise)."""
        parts = str(text).split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            low, high = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"a gamma range is LOW:HIGH with numbers > 0 (e.g. 0.5:20), got {text!r}") from None
        return cls(low, high)

    def sample(self, rng: np.random.Generator, k: int) -> NDArray[np.float64]:
        """``k`` gammas, log-uniform on [low, high]."""
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), k))

    @property
    def centre(self) -> float:
        """The geometric mean of the range (the gamma of a swarm before its first reset)."""
        return math.sqrt(self.low * self.high)

    def __str__(self) -> str:
        return f"{self.low:g}:{self.high:g}"


def _check_gamma(gamma: Any) -> Any:
    if gamma is None or isinstance(gamma, GammaRange):
        return gamma
    if isinstance(gamma, np.ndarray) and gamma.ndim == 0:
        gamma = gamma.item()  # a 0-d array is its number
    if isinstance(gamma, bool | np.bool_ | str | bytes):
        raise TypeError(f"gamma must be a number > 0, one per swarm (NaN: no filter), or None, got {gamma!r}")
    if np.ndim(gamma) == 0:
        if not isinstance(gamma, numbers.Real):
            raise TypeError(f"gamma must be a number > 0, one per swarm (NaN: no filter), or None, got {gamma!r}")
        if not (math.isfinite(gamma) and float(gamma) > 0):
            raise ValueError(f"gamma must be a finite number > 0, or None for no filter, got {gamma!r}")
        return float(gamma)
    try:
        g = np.array(gamma, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"gamma must be a number > 0, one per swarm (NaN: no filter), or None, got {gamma!r}") from None
    if g.ndim != 1:
        raise ValueError(f"gamma must be a scalar or one value per swarm (1-D), got shape {g.shape}")
    on = ~np.isnan(g)
    if np.any(on & ~(np.isfinite(g) & (g > 0))):
        raise ValueError(f"gamma must be > 0 and finite (NaN for swarms without the filter), got {gamma!r}")
    g.setflags(write=False)
    return g


def _check_flag(value: Any, name: str) -> Any:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()  # a 0-d array is its value
    if isinstance(value, bool | np.bool_):
        return bool(value)
    arr = np.array(value)
    if arr.dtype != np.bool_ or arr.ndim != 1:
        raise TypeError(f"{name} must be a bool, or (pipeline only) a bool array with one entry per swarm, got {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class ControlSpec:
    """Everything between an action and the force a robot receives (see the module docstring).

    A spec is whole: ``control=ControlSpec(condition="paper")`` has ``gamma=None`` (no filter), also
    on a front end whose own default is filtered (``SwarmCBF-v0``); give ``gamma`` in it, or pass the
    fields as keywords, which change the front end's defaults one by one.

    Frozen and validated on construction: a wrong value raises ``TypeError``/``ValueError`` naming
    the argument and what it accepts. Per-swarm arrays (``gamma``, ``condition``, ``residual``) are
    for :class:`~swarm_env.pipeline.SwarmPipeline`, which checks their length against its batch.
    """

    gamma: Any = None
    condition: Any = DEFAULT_CONDITION
    backend: str = "exact"
    action_scale: float = DEFAULT_ACTION_SCALE
    residual: Any = False
    intervention_penalty: float = 0.0
    filter_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "gamma", _check_gamma(self.gamma))
        if isinstance(self.condition, str):
            check_condition(self.condition)
        else:
            cond = np.array(self.condition, dtype=object)
            if cond.ndim != 1:
                raise ValueError(f"condition must be one of {CONDITIONS} or one per swarm (1-D), got {self.condition!r}")
            for c in cond:
                check_condition(c)
            cond.setflags(write=False)
            set_(self, "condition", cond)
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        scale = self.action_scale
        if isinstance(scale, bool) or not isinstance(scale, numbers.Real):
            raise TypeError(f"action_scale must be a number of newtons > 0, got {scale!r}")
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"action_scale must be a finite number of newtons > 0, got {scale!r}")
        set_(self, "action_scale", float(scale))
        set_(self, "residual", _check_flag(self.residual, "residual"))
        pen = self.intervention_penalty
        if isinstance(pen, bool) or not isinstance(pen, numbers.Real):
            raise TypeError(f"intervention_penalty must be a number >= 0, got {pen!r}")
        if not (math.isfinite(pen) and pen >= 0):
            raise ValueError(f"intervention_penalty must be >= 0, got {pen!r}")
        set_(self, "intervention_penalty", float(pen))
        if self.gamma is None and self.intervention_penalty:
            raise ValueError("intervention_penalty needs the safety filter (gamma is None: nothing intervenes)")
        if not isinstance(self.filter_options, Mapping):
            raise TypeError(f"filter_options must be a mapping of SafetyFilter keyword arguments, got {self.filter_options!r}")
        unknown = set(self.filter_options) - FILTER_OPTIONS
        if unknown:
            from swarm_env.config import unknown_option_error

            raise unknown_option_error("filter", sorted(unknown)[0], sorted(FILTER_OPTIONS))
        set_(self, "filter_options", dict(self.filter_options))

    @property
    def filtered(self) -> bool:
        """Whether any swarm runs behind the safety filter."""
        if self.gamma is None:
            return False
        if isinstance(self.gamma, GammaRange):
            return True
        return bool(np.any(~np.isnan(np.asarray(self.gamma, dtype=float))))

    def replace(self, **changes: Any) -> ControlSpec:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    def describe(self) -> dict[str, Any]:
        """A JSON-friendly summary (for run folders and logs)."""

        def plain(v: Any) -> Any:
            if isinstance(v, GammaRange):
                return str(v)
            return v.tolist() if isinstance(v, np.ndarray) else v

        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self)}


def warn_deprecated(message: str) -> None:
    """A ``DeprecationWarning`` attributed to the first caller outside the package (so Python's default
    filters, which show it for code in ``__main__``, do show it to the user who wrote the old name)."""
    import os
    import sys

    package = os.path.dirname(os.path.abspath(__file__))
    frame: Any = sys._getframe(1)
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(package + os.sep):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, DeprecationWarning, stacklevel=level + 1)


def renamed(owner: str, kwargs: dict[str, Any], stacklevel: int = 3) -> dict[str, Any]:
    """``kwargs`` with former names (:data:`RENAMED`) replaced by the current ones, each with a
    ``DeprecationWarning`` (``stacklevel`` is kept for callers; the warning names the user's line)."""
    out = dict(kwargs)
    for old, new in RENAMED.items():
        if old in out:
            value = out.pop(old)
            warn_deprecated(f"{owner}: {old}= is renamed {new}=; the old name goes in the next release")
            if new in out:
                raise TypeError(f"{owner}: give {new}= or its former name {old}=, not both")
            out[new] = value
    return out


def take_former_name(owner: str, kwargs: dict[str, Any], new: str, value: Any) -> Any:
    """``value``, or what ``kwargs`` gives under ``new``'s former name (popped from ``kwargs``, with a
    ``DeprecationWarning``), for functions whose other keywords are not control fields."""
    old = next((o for o, n in RENAMED.items() if n == new), None)
    if old is None or old not in kwargs:
        return value
    return renamed(owner, {old: kwargs.pop(old)}, stacklevel=5)[new]


def control_from_kwargs(owner: str, control: ControlSpec | None = None, /, **kwargs: Any) -> ControlSpec:
    """The :class:`ControlSpec` of a front end's keyword arguments.

    ``kwargs`` holds the spec's fields (values of ``None`` for ``gamma`` mean "no filter"; other
    fields left out keep the spec's defaults) and, with a ``DeprecationWarning``, their former names
    (:data:`RENAMED`). ``control``, if given, is the base the keywords change. Unknown names raise
    ``TypeError`` naming ``owner``.
    """
    kwargs = renamed(owner, kwargs, stacklevel=4)
    valid = {f.name for f in dataclasses.fields(ControlSpec)}
    unknown = set(kwargs) - valid
    if unknown:
        from swarm_env.config import unknown_option_error

        raise unknown_option_error(owner, sorted(unknown)[0], sorted(valid))
    if control is not None:
        if not isinstance(control, ControlSpec):
            raise TypeError(f"{owner}: control must be a ControlSpec, got {type(control).__name__}")
        return control.replace(**kwargs) if kwargs else control
    return ControlSpec(**kwargs)
