"""One controller model for the sweep and the evaluation: a policy, optionally behind the CBF filter.

A :class:`Controller` names a policy (``"base"``: the paper's base model; a batched callable such
as :class:`~swarm_env.policies.RandomPolicy`; a saved SB3 model or run folder) and the filter it runs behind (gamma, condition).
:func:`resolve_controllers` turns the ``{name: spec}`` mappings users write into controllers, and
:func:`load_policies` loads saved models once.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_env.control import CONDITIONS
from swarm_env.policies.sb3 import is_model_path

__all__ = ["PAPER_GAMMAS", "Controller", "load_policies", "paper_controllers", "resolve_controllers"]

#: The paper's gamma values (section 4).
PAPER_GAMMAS = (0.1, 0.5, 1.0, 5.0, 10.0, 20.0, 100.0)


def load_policies(controllers: Sequence[Controller]) -> list[Controller]:
    """Replace model paths and run folders by loaded policies (one load per path).

    A run folder's policy runs as it was trained: its residual mode and observation normalization
    come from the folder (:class:`swarm_env.training.RunPolicy`).
    """
    from swarm_env.policies.sb3 import load_policy

    cache: dict[str, Any] = {}
    out = []
    for c in controllers:
        if is_model_path(c.policy):
            key = str(c.policy)
            if key not in cache:
                try:
                    cache[key] = load_policy(key)
                except FileNotFoundError as exc:
                    raise FileNotFoundError(f"controller {c.name!r}: {exc}") from None
            policy = cache[key]
            cond = c.condition or getattr(policy, "condition", None)  # a run's own condition by default
            c = Controller(c.name, policy, c.gamma, cond, bool(getattr(policy, "residual", c.residual)), c.version)
        out.append(c)
    return out


@dataclass(frozen=True)
class Controller:
    """One controller of a sweep.

    Attributes:
        name: label in results and plots.
        policy: "base" (the paper's base model: eq. 2 without the filter, eq. 14 behind it) or a
            callable mapping local observations (swarms, robots, obs_dim) float32 to actions
            (swarms, robots, 2) in the envs' action convention (force = action_scale * action,
            32 N per unit by default; one policy shared by all robots, as in RL training).
        gamma: CBF parameter, or None for no filter.
        condition: the CBF condition, "paper" (eq. 12) or "sampled" (exact under the zero-order hold);
            None: the sweep's ``condition``.
        residual: the policy's actions are corrections to the base model (as trained with ``residual=True``).
        version: for a Python callable, a label of its code (recorded in run.json): a sweep resumes a
            callable's rows only if its version is given and unchanged.
    """

    name: str
    policy: Any = "base"
    gamma: float | None = None
    condition: str | None = None
    residual: bool = False
    version: str | None = None

    def __post_init__(self) -> None:
        if not (self.policy == "base" or callable(self.policy) or is_model_path(self.policy)):
            raise TypeError(
                f"controller {self.name!r}: policy must be 'base', a callable, or a training run folder or saved SB3 "
                f"model (.zip) that exists, got {self.policy!r}"
            )
        if self.gamma is not None and (isinstance(self.gamma, bool) or not isinstance(self.gamma, numbers.Real)):
            raise TypeError(f"controller {self.name!r}: gamma must be a number > 0 or None, got {self.gamma!r}")
        if self.gamma is not None and not (np.isfinite(self.gamma) and self.gamma > 0):
            raise ValueError(f"controller {self.name!r}: gamma must be > 0 or None, got {self.gamma!r}")
        if not isinstance(self.residual, bool):
            raise TypeError(f"controller {self.name!r}: residual must be a bool, got {self.residual!r}")
        if self.residual and self.policy == "base":
            raise ValueError(f"controller {self.name!r}: residual=True needs a policy (the base model is the reference itself)")
        if self.condition is not None and self.condition not in CONDITIONS:
            raise ValueError(f"controller {self.name!r}: condition must be one of {CONDITIONS} or None, got {self.condition!r}")


def paper_controllers(
    gammas: Sequence[float | None] = (None, *PAPER_GAMMAS), condition: str | None = None, suffix: str = ""
) -> dict[str, Controller]:
    """The paper's suite: the base model without CBF ("none") and behind the CBF at each gamma.

    ``condition`` fixes the CBF condition of the gamma controllers (None: the sweep's); ``suffix`` is
    appended to their names (e.g. ``" sampled"``, to run both conditions in one sweep).
    """
    out = {}
    for g in gammas:
        name = "none" if g is None else f"gamma={g:g}{suffix}"
        out[name] = Controller(name, "base", None if g is None else float(g), None if g is None else condition)
    return out


def resolve_controllers(controllers: Mapping[str, Any] | Sequence[Controller] | None) -> list[Controller]:
    """Accept {name: spec}. A spec is a :class:`Controller`; "base" (no CBF); "base+cbf" (gamma 5);
    a policy callable; the path of a saved stable-baselines3 model (``*.zip``); or
    ``{"policy": <any of those>, "gamma": <float or None>, "condition": "paper" | "sampled"}``."""
    if controllers is None:
        return list(paper_controllers().values())
    if isinstance(controllers, str):
        raise TypeError("controllers must be a mapping of name -> spec, not a string")
    if isinstance(controllers, Mapping):
        out = []
        for name, spec in controllers.items():
            if isinstance(spec, Controller):
                out.append(spec)
            elif isinstance(spec, Mapping):
                unknown = set(spec) - {"policy", "gamma", "condition", "residual", "version"}
                if unknown:
                    raise TypeError(
                        f"controller {name!r}: unknown keys {sorted(unknown)}; "
                        "allowed: policy, gamma, condition, residual, version"
                    )
                policy = spec.get("policy", "base")
                gamma = spec.get("gamma", 5.0 if policy == "base+cbf" else None)
                out.append(
                    Controller(
                        str(name),
                        "base" if policy == "base+cbf" else policy,
                        gamma,
                        spec.get("condition"),
                        spec.get("residual", False),
                        spec.get("version"),
                    )
                )
            elif spec == "base+cbf":
                out.append(Controller(str(name), "base", 5.0))
            else:
                out.append(Controller(str(name), spec))
    else:
        out = list(controllers)
        if not all(isinstance(c, Controller) for c in out):
            raise TypeError("controllers must be a mapping of name -> spec or a sequence of Controller")
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise ValueError(f"controller names must be unique, got {names}")
    if not out:
        raise ValueError("controllers must not be empty")
    return out
