"""The sweep's simulation: a batch of runs stepped together, and its reduction to result rows.

Every (controller, omega, trial) run is one swarm of a :class:`~swarm_env.core.SwarmCore` batch:
runs of equal duration are stepped together (the periodic field takes one period per swarm, the
CBF filter one gamma per swarm), so a sweep is a handful of large batched simulations, not
thousands of small ones.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from swarm_env import _accel
from swarm_env.config import SwarmConfig, make_layout
from swarm_env.control import take_former_name
from swarm_env.evaluation.results import COLUMNS
from swarm_env.metrics import lockin, rho_Tf, run_duration
from swarm_env.policies import Controller, load_policies, resolve_controllers
from swarm_env.rollout import StepRecord, controller_actions, rollout
from swarm_env.tasks import forcing_field

__all__ = ["FRAGMENT_CHECKS", "Trace", "initial_positions", "simulate", "timeseries"]

#: A run is "fragmented" when its swarm is torn over the measurement window: the union of its r_v
#: neighbour graphs at this many evenly spaced instants of the window has more than one component,
#: i.e. some group of robots never came within r_v of the rest during the window. Its rho_Tf then
#: measures debris, not a deformation. (A swarm whose columns part while stretched and close up again
#: while squeezed is one swarm deforming, and is not fragmented.)
FRAGMENT_CHECKS = 20

#: One run of a batch: (controller, omega in rad/s, trial).
Run = tuple[Controller, float, int]


def initial_positions(config: SwarmConfig, seed: int, trial: int) -> np.ndarray:
    """Trial ``trial``'s perturbed initial layout: the same for every controller and frequency
    (common random numbers), drawn from ``np.random.default_rng([seed, trial])``."""
    rng = np.random.default_rng([seed, trial])
    nominal = make_layout(config, rng)
    return nominal + rng.uniform(-config.init_noise, config.init_noise, nominal.shape)


@dataclass
class Trace:
    """Recorded time series of a batch: t (T,), rho and min_distance (batch, T), fallback counts."""

    t: np.ndarray
    rho: np.ndarray
    min_distance: np.ndarray
    max_extent: np.ndarray
    fallback: np.ndarray
    fragmented: np.ndarray | None = None


class _Recorder:
    """What :func:`simulate` records after every step: rho = l_y / l_x, the largest extent, the
    minimum inter-robot distance, and at the instants ``checks`` marks the union of the swarms' r_v
    neighbour graphs (a (batch, N, N) mask for small swarms, the neighbour list's edges for large
    ones, which need no (batch, N, N) array)."""

    def __init__(self, config: SwarmConfig, core: Any, bsz: int, steps: int, checks: np.ndarray | None) -> None:
        self.config, self.core, self.checks = config, core, checks
        self.rho = np.empty((bsz, steps + 1))
        self.min_distance = np.empty((bsz, steps + 1))
        self.extent = np.empty((bsz, steps + 1))
        n = config.n_robots
        self.seen = None if checks is None or core.sparse else np.zeros((bsz, n, n), dtype=bool)
        self.seen_edges: list[tuple[np.ndarray, np.ndarray]] = []

    def record(self, k: int, min_distance: bool = True) -> None:
        """Record state ``k``; ``min_distance=False``: its minimum distance comes from elsewhere."""
        core, config, checks = self.core, self.config, self.checks
        e = _accel.extents(core.positions)
        self.rho[:, k] = e[:, 1] / np.maximum(e[:, 0], 1e-12)
        self.extent[:, k] = e.max(axis=1)
        if min_distance:
            self.min_distance[:, k] = core.min_distance()
        if checks is not None and checks[:, k].any():
            sel = checks[:, k]
            if self.seen is not None:
                p = core.positions[sel]
                self.seen[sel] |= ((p[:, :, None, :] - p[:, None, :, :]) ** 2).sum(-1) <= config.r_v**2
            else:
                from swarm_env.neighbours import edges

                ed = edges(core)
                keep = (ed.dx * ed.dx + ed.dy * ed.dy <= config.r_v**2) & sel[ed.src // config.n_robots]
                self.seen_edges.append((ed.src[keep], ed.dst[keep]))

    def fragmented(self) -> np.ndarray:
        """Per swarm: the union of its checked r_v graphs has more than one component."""
        bsz = self.rho.shape[0]
        split = np.zeros(bsz, dtype=bool)
        if self.checks is None:
            return split
        checked = self.checks.any(axis=1)
        if self.seen is not None:
            from swarm_env.metrics import components

            split[checked] = components(self.seen[checked]) > 1
        else:
            from swarm_env.neighbours import components_from_edges

            src = np.concatenate([s for s, _ in self.seen_edges]) if self.seen_edges else np.zeros(0, np.int64)
            dst = np.concatenate([d for _, d in self.seen_edges]) if self.seen_edges else np.zeros(0, np.int64)
            split[checked] = components_from_edges(src, dst, bsz, self.config.n_robots)[checked] > 1
        return split


def _pipeline(
    config: SwarmConfig,
    controllers: Sequence[Controller],
    periods: np.ndarray,
    backend: str,
    amplitude: float | None,
    wavelength: float | None,
    condition: str,
) -> Any:
    """The batch's pipeline: one forcing period, gamma and condition per swarm; the base model's
    swarms (and residual policies') as residual swarms."""
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import PeriodicTask

    field = forcing_field(config, periods, amplitude, wavelength)  # one period per swarm
    gammas = np.array([np.nan if c.gamma is None else c.gamma for c in controllers])
    is_base = np.array([c.policy == "base" or c.residual for c in controllers])  # residual: base model + action
    conditions = np.array([c.condition or condition for c in controllers], dtype=object)
    # a policy trained on observations with the control entries appended (the gap task's) gets them;
    # the others read the first entries, the same layout (swarm_env.policies.sb3)
    from swarm_env.evaluation.episodes import observing_task

    task = observing_task(PeriodicTask(), [c.policy for c in controllers])
    return SwarmPipeline(
        config.replace(field=field),
        task,
        batch_size=len(controllers),
        gamma=None if np.isnan(gammas).all() else gammas,
        backend=backend,
        residual=is_base,
        condition=conditions,
    )


def simulate(
    config: SwarmConfig,
    controllers: Sequence[Controller],
    periods: np.ndarray,
    positions0: np.ndarray,
    steps: int,
    *,
    backend: str = "exact",
    amplitude: float | None = None,
    wavelength: float | None = None,
    progress: Any = None,
    condition: str = "paper",
    check_connectivity: np.ndarray | None = None,
    **former: Any,
) -> Trace:
    """Step a batch: swarm k runs ``controllers[k]`` under the periodic field (19) of period ``periods[k]``.

    ``check_connectivity``, a (batch, steps + 1) mask, marks the instants at which each swarm's r_v
    neighbour graph is taken; ``Trace.fragmented`` says whether the union of those graphs (an edge
    where two robots were within r_v at any of the instants) has more than one component.
    ``positions0`` is (batch, robots, 2); velocities start at zero. Controllers without their own
    ``condition`` use the argument ``condition`` ("paper", eq. 12, by default: the paper's sweep). Records rho(t) = l_y / l_x,
    the minimum inter-robot distance and the largest extent max(l_x, l_y) after every step.
    The batch runs through one :class:`~swarm_env.pipeline.SwarmPipeline`: the base-model
    controllers as residual swarms with a zero correction (exactly the paper's controller: eq. 14
    behind the filter, eq. 2 without), policies with their actions (as corrections to the base model
    for ``residual`` controllers), the filter on the swarms with a gamma.
    """
    condition = take_former_name("simulate", former, "condition", condition)
    if former:
        raise TypeError(f"simulate() got unexpected keyword arguments {sorted(former)}")
    bsz = len(controllers)
    pipe = _pipeline(config, controllers, periods, backend, amplitude, wavelength, condition)
    # the paper's protocol: the layout perturbed by +-init_noise, whatever the filter's safe set says
    # (the hexagonal and ring layouts can start a pair closer than r_s); the sweep measures what follows
    pipe.reset(positions=positions0, allow_unsafe=True)
    rec = _Recorder(config, pipe.core, bsz, steps, check_connectivity)
    fallback = np.zeros(bsz, dtype=np.int64)
    on = pipe.filtered
    rec.record(0)
    # a step that computes or uses the pair summary of its start state (the base model's pair term, the
    # paper condition's kernel) hands it over in Transition.prev_pairs: then the minimum distance of
    # state k is taken from step k instead of a second pass over the pairs after step k - 1 (the same numbers)
    deferred = False

    def on_step(step: StepRecord) -> None:
        nonlocal deferred
        tr = step.transition
        if deferred:
            if tr.prev_pairs is None:
                raise RuntimeError("the pipeline stopped handing over the pair summary of a step's start state")
            rec.min_distance[:, step.k] = tr.prev_pairs.min_distance
        deferred = tr.prev_pairs is not None  # the next step hands over state k + 1's
        if tr.report is not None:
            fallback[on] += tr.report.fallback.sum(axis=1)
        rec.record(step.k + 1, min_distance=not deferred)
        if progress is not None:
            progress.update(bsz)

    act = controller_actions(controllers, config.n_robots)
    rollout(pipe, act, steps, observe=act.needs_observations, on_step=on_step)
    if deferred:
        rec.min_distance[:, steps] = pipe.core.min_distance()
    t = np.arange(steps + 1) * config.T_c
    return Trace(
        t=t, rho=rec.rho, min_distance=rec.min_distance, max_extent=rec.extent, fallback=fallback, fragmented=rec.fragmented()
    )


def _window_checks(config: SwarmConfig, periods: np.ndarray, steps: int, window_offset: float) -> np.ndarray:
    """The (batch, steps + 1) mask of the FRAGMENT_CHECKS instants of each run's measurement window
    (eq. 20's [T_o - T_f/2, T_o + T_f/2]) at which its connectivity is taken."""
    t_end = steps * config.T_c
    checks = np.zeros((len(periods), steps + 1), dtype=bool)
    for k, period in enumerate(periods):
        lo = t_end - (window_offset + 1.0) * period
        instants = np.linspace(lo, lo + period, FRAGMENT_CHECKS)
        checks[k, np.clip(np.round(instants / config.T_c).astype(int), 0, steps)] = True
    return checks


def _sweep_chunk(
    config: SwarmConfig,
    chunk: list[Run],
    steps: int,
    seed: int,
    backend: str,
    window_offset: float,
    progress: Any = None,
) -> pd.DataFrame:
    """Simulate one batch of runs of equal length and reduce every run to its result row."""
    pos0 = np.stack([initial_positions(config, seed, tr) for _, _, tr in chunk])
    periods = np.array([2 * math.pi / w for _, w, _ in chunk])
    checks = _window_checks(config, periods, steps, window_offset)
    trace = simulate(
        config, [c for c, _, _ in chunk], periods, pos0, steps, backend=backend, progress=progress, check_connectivity=checks
    )
    out = []
    for k, (c, w, tr) in enumerate(chunk):
        gain, phase = lockin(trace.rho[k], trace.t, periods[k])
        out.append(
            {
                "controller": c.name,
                "gamma": c.gamma,
                "condition": c.condition if c.gamma is not None else None,
                "omega": w,
                "period": periods[k],
                "trial": tr,
                "rho_Tf": rho_Tf(trace.rho[k], trace.t, periods[k], T_o=trace.t[-1] - (window_offset + 0.5) * periods[k]),
                "gain": gain,
                "phase": phase,
                "min_distance": float(trace.min_distance[k].min()),
                "max_extent": float(trace.max_extent[k].max()),
                "fallback_fraction": float(trace.fallback[k]) / (steps * config.n_robots),
                "fragmented": bool(trace.fragmented[k]) if trace.fragmented is not None else False,
            }
        )
    return pd.DataFrame(out, columns=COLUMNS)


def timeseries(
    controllers: Mapping[str, Any] | Sequence[Controller] | None = None,
    case: int | SwarmConfig = 1,
    period: float = 8.0,
    duration: float | None = None,
    trial: int = 0,
    seed: int = 0,
    backend: str = "exact",
    condition: str = "paper",
    **config_overrides: Any,
) -> pd.DataFrame:
    """Time-domain runs (the paper's Figs. 3-4): rho(t) and the minimum distance for every controller
    at one forcing period; returns a long DataFrame (controller, gamma, t, rho, min_distance)."""
    condition = take_former_name("timeseries", config_overrides, "condition", condition)
    config = (
        case.replace(**config_overrides) if isinstance(case, SwarmConfig) else SwarmConfig.paper_case(case, **config_overrides)
    )
    ctrls = load_policies(resolve_controllers(controllers))
    duration = run_duration(period) if duration is None else float(duration)
    steps = int(math.ceil(duration / config.T_c - 1e-9))
    pos0 = np.broadcast_to(initial_positions(config, seed, trial), (len(ctrls), config.n_robots, 2))
    trace = simulate(config, ctrls, np.full(len(ctrls), period), pos0, steps, backend=backend, condition=condition)
    frames = [
        pd.DataFrame(
            {
                "controller": c.name,
                "gamma": c.gamma,
                "period": period,
                "t": trace.t,
                "rho": trace.rho[k],
                "min_distance": trace.min_distance[k],
            }
        )
        for k, c in enumerate(ctrls)
    ]
    return pd.concat(frames, ignore_index=True)
