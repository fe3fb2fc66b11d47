"""Frequency-response evaluator: inject the periodic field (19), record rho(t), report rho_Tf (20)."""

from __future__ import annotations

import math
import numbers
import warnings
from typing import Any

import gymnasium
import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from swarm_env.fields import PeriodicField
from swarm_env.metrics import lockin, rho_Tf, run_duration
from swarm_env.tasks import forcing_field

__all__ = ["FrequencyResponseEvaluator", "GymFrequencyResponse", "ParallelFrequencyResponse"]


class _Recorder:
    """Shared by the PettingZoo and Gymnasium versions: field injection and the recorded series."""

    period: float
    omega: float
    field: PeriodicField
    T_o: float | None
    _core: Any
    t: list[float]
    rho: list[float]
    min_distance: list[float]

    def _setup(
        self,
        core: Any,
        period: float,
        amplitude: float | None,
        wavelength: float | None,
        T_o: float | None,
        episode_s: float,
    ) -> None:
        if isinstance(period, bool) or not isinstance(period, numbers.Real) or not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds (T_f), got {period!r}")
        cfg = core.config
        self.period = float(period)
        self.omega = 2 * math.pi / self.period
        # the configured field (19) (its amplitude, wavelength, axis, phase) at this period, as the sweep uses it
        base = cfg if isinstance(cfg.make_field(), PeriodicField) else cfg.replace(field="periodic")
        self.field = forcing_field(base, self.period, amplitude, wavelength)
        self.T_o = T_o
        self._core = core
        if episode_s < self.period:
            raise ValueError(f"the episode ({episode_s:g} s) is shorter than one forcing period T_f = {self.period:g} s")
        if episode_s < run_duration(self.period):
            warnings.warn(
                f"episodes of {episode_s:g} s are shorter than max(3 T_f, 30 s) = {run_duration(self.period):g} s: "
                "rho_Tf may include transients",
                stacklevel=3,
            )
        core.set_field(self.field)
        self._clear()

    def _clear(self) -> None:
        self.t: list[float] = []
        self.rho: list[float] = []
        self.min_distance: list[float] = []

    def _record(self) -> None:
        core = self._core
        self.t.append(float(core.time[0]))
        self.rho.append(float(core.aspect_ratio()[0]))
        self.min_distance.append(float(core.min_distance()[0]))

    def result(self) -> dict[str, float]:
        """rho_Tf (eq. 20), lock-in gain and phase (deg) of rho at omega, and the run's min distance."""
        t, rho = np.array(self.t), np.array(self.rho)
        if len(t) < 2 or t[-1] - t[0] < self.period:
            raise ValueError(f"recorded {t[-1] - t[0] if len(t) else 0:g} s, need at least one period ({self.period:g} s)")
        gain, phase = lockin(rho, t, self.period)
        return {
            "omega": self.omega,
            "period": self.period,
            "rho_Tf": rho_Tf(rho, t, self.period, self.T_o),
            "gain": gain,
            "phase": phase,
            "min_distance": float(np.min(self.min_distance)),
        }


def FrequencyResponseEvaluator(
    env: Any,
    period: float,
    amplitude: float | None = None,
    wavelength: float | None = None,
    T_o: float | None = None,
) -> ParallelFrequencyResponse | GymFrequencyResponse:
    """Measure a controller's deformability at one forcing period, on any swarm env.

    A factory: it returns :class:`ParallelFrequencyResponse` for the PettingZoo parallel env
    (optionally behind :class:`CBFSafetyFilter`) and :class:`GymFrequencyResponse` for the Gymnasium
    ``SwarmCBF-v0`` env (both wrappers can also be built directly). The wrapper replaces the
    attractant field with the periodic field (19) c = A cos(2 pi x / lambda) sin(2 pi t / T_f),
    records rho(t) = l_y / l_x and the minimum inter-robot distance after every step, and at the end of the episode reports, under
    ``infos[...]["frequency_response"]`` (PettingZoo: every agent's info; Gymnasium: ``info``), and
    through :meth:`result`:

    * ``rho_Tf``: eq. (20), max - min of rho over [T_o - T_f/2, T_o + T_f/2]; by default T_o is half
      a period before the end of the episode (the last full period, after the transients);
    * ``gain``, ``phase``: first harmonic of rho at omega = 2 pi / T_f (least-squares lock-in over the
      second half of the episode; phase in degrees relative to sin(2 pi t / T_f));
    * ``min_distance``: minimum inter-robot distance over the episode.

    Episodes should last at least max(3 T_f, 30 s) (a warning says so otherwise).

    Example:
        >>> import swarm_env
        >>> from swarm_env.wrappers import FrequencyResponseEvaluator
        >>> env = FrequencyResponseEvaluator(swarm_env.parallel_env(gamma=5.0, max_episode_steps=1500), period=2.0)
        >>> policy = swarm_env.BaseModelPolicy()
        >>> obs, infos = env.reset(seed=0)
        >>> while env.agents:
        ...     obs, rewards, terms, truncs, infos = env.step(policy(obs, infos))
        >>> sorted(infos["robot_0"]["frequency_response"])
        ['gain', 'min_distance', 'omega', 'period', 'phase', 'rho_Tf']
    """
    if isinstance(env, gymnasium.vector.VectorEnv):
        raise TypeError(
            "FrequencyResponseEvaluator wraps one env; for batches of swarms use "
            "swarm_env.evaluation.frequency_sweep, which runs them as one batched simulation"
        )
    if isinstance(env, gymnasium.Env):
        return GymFrequencyResponse(env, period, amplitude, wavelength, T_o)
    return ParallelFrequencyResponse(env, period, amplitude, wavelength, T_o)


class ParallelFrequencyResponse(BaseParallelWrapper, _Recorder):
    """The frequency-response recorder on the PettingZoo parallel env (see :func:`FrequencyResponseEvaluator`)."""

    def __init__(
        self,
        env: Any,
        period: float,
        amplitude: float | None = None,
        wavelength: float | None = None,
        T_o: float | None = None,
    ) -> None:
        core = getattr(getattr(env, "unwrapped", None), "core", None)
        if core is None:
            raise TypeError(f"FrequencyResponseEvaluator wraps a swarm_env env, got {type(env).__name__}")
        BaseParallelWrapper.__init__(self, env)
        pipe = env.unwrapped.pipeline
        steps = pipe.max_episode_steps if pipe.max_episode_steps is not None else pipe.config.max_steps
        self._setup(core, period, amplitude, wavelength, T_o, steps * pipe.config.T_c)

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._core.set_field(self.field)
        obs, infos = self.env.reset(seed=seed, options=options)
        self._clear()
        self._record()
        return obs, infos

    def step(self, actions: dict[str, Any]):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self._record()
        if not self.env.unwrapped.agents:
            fr = self.result()
            for a in infos:
                infos[a]["frequency_response"] = dict(fr)
        return obs, rewards, terms, truncs, infos


def _time_limit(env: Any) -> int | None:
    """The episode length of a Gymnasium env: its TimeLimit wrapper's, or its spec's; None if it has neither."""
    e = env
    while isinstance(e, gymnasium.Wrapper):
        if isinstance(e, gymnasium.wrappers.TimeLimit):
            return int(e._max_episode_steps)
        e = e.env
    spec = getattr(env, "spec", None)
    return spec.max_episode_steps if spec is not None and spec.max_episode_steps else None


class GymFrequencyResponse(gymnasium.Wrapper, _Recorder):
    """The frequency-response recorder on the Gymnasium ``SwarmCBF-v0`` env (see :func:`FrequencyResponseEvaluator`)."""

    def __init__(
        self,
        env: gymnasium.Env,
        period: float,
        amplitude: float | None = None,
        wavelength: float | None = None,
        T_o: float | None = None,
    ) -> None:
        core = getattr(env.unwrapped, "core", None)
        if core is None:
            raise TypeError(f"FrequencyResponseEvaluator wraps a swarm_env env, got {type(env.unwrapped).__name__}")
        gymnasium.Wrapper.__init__(self, env)
        steps = _time_limit(env)
        if steps is None:
            raise ValueError(
                "FrequencyResponseEvaluator reports at the end of an episode, and this Gymnasium env never ends one: "
                "make it with gymnasium.make('SwarmCBF-v0', max_episode_steps=...) or wrap it in gymnasium.wrappers.TimeLimit"
            )
        episode_s = steps * core.config.T_c
        self._setup(core, period, amplitude, wavelength, T_o, episode_s)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._core.set_field(self.field)
        obs, info = self.env.reset(seed=seed, options=options)
        self._clear()
        self._record()
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._record()
        if terminated or truncated:
            info = {**info, "frequency_response": self.result()}
        return obs, reward, terminated, truncated, info
