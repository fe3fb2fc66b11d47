"""Controller specs for the evaluator: the base model, any policy callable, a saved SB3 model; each
optionally behind the CBF filter."""

from __future__ import annotations

import numbers
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PAPER_GAMMAS", "Controller", "SB3Policy", "load_policies", "paper_controllers", "resolve_controllers"]

#: The paper's gamma values (section 4).
PAPER_GAMMAS = (0.1, 0.5, 1.0, 5.0, 10.0, 20.0, 100.0)

Policy = Callable[[NDArray[np.float32]], NDArray[np.float64]]


def _is_model_path(policy: Any) -> bool:
    """A saved SB3 model (``.zip``) or a training run folder (``swarm-env train --out``)."""
    import os

    return isinstance(policy, str | os.PathLike) and (str(policy).endswith(".zip") or os.path.isdir(policy))


def load_policies(controllers: Sequence[Controller]) -> list[Controller]:
    """Replace model paths and run folders by loaded policies (one load per path).

    A run folder's policy runs as it was trained: its residual mode and observation normalization
    come from the folder (:class:`swarm_env.training.RunPolicy`).
    """
    from swarm_env.training import load_policy

    cache: dict[str, Any] = {}
    out = []
    for c in controllers:
        if _is_model_path(c.policy):
            key = str(c.policy)
            if key not in cache:
                try:
                    cache[key] = load_policy(key)
                except FileNotFoundError as exc:
                    raise FileNotFoundError(f"controller {c.name!r}: {exc}") from None
            policy = cache[key]
            cond = c.condition or getattr(policy, "cbf_condition", None)  # a run's own condition by default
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
            None: the sweep's ``cbf_condition``.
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
        if not (self.policy == "base" or callable(self.policy) or _is_model_path(self.policy)):
            raise TypeError(
                f"controller {self.name!r}: policy must be 'base', a callable or the path of a saved SB3 model (.zip), "
                f"got {self.policy!r}"
            )
        if self.gamma is not None and (isinstance(self.gamma, bool) or not isinstance(self.gamma, numbers.Real)):
            raise TypeError(f"controller {self.name!r}: gamma must be a number > 0 or None, got {self.gamma!r}")
        if self.gamma is not None and not (np.isfinite(self.gamma) and self.gamma > 0):
            raise ValueError(f"controller {self.name!r}: gamma must be > 0 or None, got {self.gamma!r}")
        if not isinstance(self.residual, bool):
            raise TypeError(f"controller {self.name!r}: residual must be a bool, got {self.residual!r}")
        if self.residual and self.policy == "base":
            raise ValueError(f"controller {self.name!r}: residual=True needs a policy (the base model is the reference itself)")
        if self.condition is not None and self.condition not in ("paper", "sampled"):
            raise ValueError(f"controller {self.name!r}: condition must be 'paper', 'sampled' or None, got {self.condition!r}")


class SB3Policy:
    """A saved stable-baselines3 model as a controller (loaded once, on the CPU).

    Two kinds of model are recognised from the model's observation space:

    * **per-robot** (observation shape ``(obs_dim,)``, action ``(2,)``): one policy shared by all
      robots, applied to every robot's local observation (how RL trains on the robot-slot VecEnv);
    * **centralized** (observation ``(N * obs_dim,)``, action ``(2N,)``): a model trained on
      ``SwarmCBF-v0``, applied to each swarm's flattened observation.

    The model's actions are clipped to [-1, 1] (its action space) and returned in action units;
    the pipeline scales them by ``action_scale``, as in every env.
    """

    path: str
    model: Any
    obs_dim: int

    def __init__(self, path: str, algo: str | None = None) -> None:
        try:
            import stable_baselines3 as sb3
        except ImportError as exc:  # pragma: no cover - optional extra
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled('SB3 policies need: pip install -c constraints.txt "swarm-env[rl]"') from exc
        names = ["PPO", "SAC", "TD3", "A2C", "DDPG"] if algo is None else [algo]  # a bare .zip: try each
        for name in names:
            cls = getattr(sb3, name, None)
            if cls is None or not hasattr(cls, "load"):
                raise ValueError(f"algo must name a stable_baselines3 algorithm class (PPO, SAC, ...), got {name!r}")
        self.path = str(path)
        if not os.path.exists(self.path):
            raise FileNotFoundError(f"no saved model at {self.path}")
        errors = []
        self.model = None
        for name in names:
            try:
                self.model = getattr(sb3, name).load(self.path, device="cpu")
                break
            except Exception as exc:  # SB3 raises AssertionError/KeyError/TypeError/BadZipFile for other files
                errors.append(f"{name}: {type(exc).__name__}")
        if self.model is None:
            raise ValueError(f"{self.path} is not a saved stable-baselines3 model ({', '.join(errors)})")
        self.obs_dim = int(np.prod(self.model.observation_space.shape))

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        b, n, d = obs.shape
        if self.obs_dim == d:  # per-robot policy
            act, _ = self.model.predict(obs.reshape(b * n, d), deterministic=True)
        elif self.obs_dim == n * d:  # centralized SwarmCBF-v0 policy
            act, _ = self.model.predict(obs.reshape(b, n * d), deterministic=True)
        else:
            raise ValueError(
                f"the model at {self.path} takes observations of size {self.obs_dim}; this swarm gives {d} per robot "
                f"({n * d} per swarm): it was trained on another configuration"
            )
        return np.clip(np.asarray(act, dtype=np.float64), -1, 1).reshape(b, n, 2)

    def __repr__(self) -> str:
        return f"SB3Policy({self.path!r})"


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
