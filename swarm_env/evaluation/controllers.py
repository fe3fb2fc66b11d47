"""Controller specs for the evaluator: the base model, any policy callable, a saved SB3 model; each
optionally behind the CBF filter."""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PAPER_GAMMAS", "Controller", "SB3Policy", "paper_controllers", "resolve_controllers"]

#: The paper's gamma values (section 4).
PAPER_GAMMAS = (0.1, 0.5, 1.0, 5.0, 10.0, 20.0, 100.0)

Policy = Callable[[NDArray[np.float32]], NDArray[np.float64]]


@dataclass(frozen=True)
class Controller:
    """One controller of a sweep.

    Attributes:
        name: label in results and plots.
        policy: "base" (the paper's base model: eq. 2 without the filter, eq. 14 behind it) or a
            callable mapping local observations (swarms, robots, obs_dim) float32 to inputs
            (swarms, robots, 2) in newtons (one policy shared by all robots, as in RL training).
        gamma: CBF parameter, or None for no filter.
    """

    name: str
    policy: Any = "base"
    gamma: float | None = None

    def __post_init__(self) -> None:
        if not (self.policy == "base" or callable(self.policy)):
            raise TypeError(f"controller {self.name!r}: policy must be 'base' or a callable, got {self.policy!r}")
        if self.gamma is not None and (isinstance(self.gamma, bool) or not isinstance(self.gamma, numbers.Real)):
            raise TypeError(f"controller {self.name!r}: gamma must be a number > 0 or None, got {self.gamma!r}")
        if self.gamma is not None and not (np.isfinite(self.gamma) and self.gamma > 0):
            raise ValueError(f"controller {self.name!r}: gamma must be > 0 or None, got {self.gamma!r}")


class SB3Policy:
    """A saved stable-baselines3 model as a shared per-robot policy (loaded lazily).

    The model must act on one robot's local observation and output its action in [-1, 1]^2, scaled
    by ``u_max`` newtons (the convention of the per-robot vector env).
    """

    def __init__(self, path: str, u_max: float, algo: str = "PPO") -> None:
        try:
            import stable_baselines3 as sb3
        except ImportError as exc:  # pragma: no cover - optional extra
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled('SB3 policies need: pip install -c constraints.txt "swarm-env[rl]"') from exc
        cls = getattr(sb3, algo, None)
        if cls is None:
            raise ValueError(f"algo must name a stable_baselines3 algorithm class (PPO, SAC, ...), got {algo!r}")
        self.model = cls.load(path, device="cpu")
        self.u_max = float(u_max)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        b, n, d = obs.shape
        act, _ = self.model.predict(obs.reshape(b * n, d), deterministic=True)
        return np.clip(np.asarray(act, dtype=np.float64), -1, 1).reshape(b, n, 2) * self.u_max


def paper_controllers(gammas: Sequence[float | None] = (None, *PAPER_GAMMAS)) -> dict[str, Controller]:
    """The paper's suite: the base model without CBF ("none") and behind the CBF at each gamma."""
    out = {}
    for g in gammas:
        name = "none" if g is None else f"gamma={g:g}"
        out[name] = Controller(name, "base", None if g is None else float(g))
    return out


def resolve_controllers(controllers: Mapping[str, Any] | Sequence[Controller] | None) -> list[Controller]:
    """Accept {name: spec} with spec a Controller, "base", a callable, or {"policy": ..., "gamma": ...}."""
    if controllers is None:
        return list(paper_controllers().values())
    if isinstance(controllers, Mapping):
        out = []
        for name, spec in controllers.items():
            if isinstance(spec, Controller):
                out.append(spec)
            elif isinstance(spec, Mapping):
                unknown = set(spec) - {"policy", "gamma"}
                if unknown:
                    raise TypeError(f"controller {name!r}: unknown keys {sorted(unknown)}; allowed: policy, gamma")
                out.append(Controller(str(name), spec.get("policy", "base"), spec.get("gamma")))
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
