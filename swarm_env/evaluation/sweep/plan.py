"""The sweep's plan: its arguments checked, the (controller, omega, trial) runs, their lengths, the
batches they are simulated in, and the memory those batches need."""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.control import check_condition
from swarm_env.evaluation.sweep.simulation import Run
from swarm_env.metrics import run_duration
from swarm_env.policies import Controller, load_policies, resolve_controllers
from swarm_env.tasks import forcing_field

__all__ = ["DEFAULT_OMEGAS", "MEMORY_LIMIT", "RunPlan"]

#: Largest memory (bytes) the recorded traces of one batch may take; larger sweeps are refused up front.
MEMORY_LIMIT = 8 * 2**30

#: 15 frequencies from 0.1 to 10 rad/s, log-spaced (the paper's Figs. 5-7 span this range).
DEFAULT_OMEGAS = tuple(np.round(np.logspace(-1, 1, 15), 6))

#: A batch: its runs' number of steps, and the runs.
Batch = tuple[int, list[Run]]


def _is_int_at_least(value: Any, low: int) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Integral) and int(value) >= low


def check_arguments(
    trials: Any,
    seed: Any,
    backend: str,
    omegas: Any,
    window_offset: float,
    min_periods: float,
    max_batch: int,
    workers: Any,
    executor: Any,
) -> tuple[int, list[float]]:
    """Refuse a bad argument with a message that names it; returns (trials, omegas) as int and floats."""
    if not _is_int_at_least(trials, 1):
        raise ValueError(f"trials must be an int >= 1, got {trials!r}")
    if not _is_int_at_least(seed, 0):
        raise ValueError(f"seed must be an int >= 0 (the sweep is reproducible from it), got {seed!r}")
    if backend not in ("exact", "cvxpy"):
        raise ValueError(f"backend must be 'exact' or 'cvxpy', got {backend!r}")
    omegas = [float(w) for w in np.atleast_1d(np.asarray(omegas, dtype=float))]
    if not omegas or any(not (math.isfinite(w) and w > 0) for w in omegas):
        raise ValueError(f"omegas must be positive finite frequencies in rad/s, got {omegas!r}")
    if len({round(w, 9) for w in omegas}) != len(omegas):
        raise ValueError(f"omegas must be distinct, got {omegas!r}")
    if not (math.isfinite(window_offset) and window_offset >= 0):
        raise ValueError(f"window_offset must be >= 0 (periods before the last one), got {window_offset!r}")
    if window_offset + 1 > min_periods:
        raise ValueError(f"window_offset + 1 = {window_offset + 1:g} periods must fit in min_periods = {min_periods:g}")
    if max_batch < 1:
        raise ValueError(f"max_batch must be >= 1, got {max_batch!r}")
    if not _is_int_at_least(workers, 1):
        raise ValueError(f"workers must be an int >= 1 (worker processes), got {workers!r}")
    if workers > 1 and executor is not None:
        raise ValueError("give workers or an executor, not both (the executor decides where batches run)")
    return int(trials), omegas


def resolve_case(case: int | SwarmConfig, config_overrides: Mapping[str, Any], condition: str) -> tuple[SwarmConfig, int | None]:
    """The swarm's configuration and the paper case number (None for a SwarmConfig), checked: the
    field must be periodic and ``condition`` a known one."""
    if isinstance(case, SwarmConfig):
        config = case.replace(**config_overrides) if config_overrides else case
        case_id = None
    else:
        config = SwarmConfig.paper_case(case, **config_overrides)
        case_id = case
    forcing_field(config, [1.0])  # fails early if the configured field is not periodic
    check_condition(condition)
    return config, case_id


def sweep_controllers(controllers: Any, condition: str) -> list[Controller]:
    """The controllers, their policies loaded; a filtered one without its own condition takes
    ``condition`` (recorded in its rows). A trained policy from another task is swept, with a warning."""
    out = [
        replace(c, condition=c.condition or condition) if c.gamma is not None else c
        for c in load_policies(resolve_controllers(controllers))
    ]
    for c in out:
        trained = getattr(c.policy, "task_spec", None)
        if trained and trained.get("name") != "periodic":
            warnings.warn(
                f"controller {c.name!r} was trained on the {trained.get('name')!r} task and is swept under the periodic "
                "field (19), which it has not seen: its swarm may tear (train with --task periodic for a frequency response)",
                stacklevel=3,
            )
    return out


def _steps(omega: float, min_periods: float, min_time: float, T_c: float) -> int:
    """A run's number of steps at ``omega``: max(min_periods T_f, min_time) seconds."""
    return int(math.ceil(run_duration(2 * math.pi / omega, min_periods, min_time) / T_c - 1e-9))


def check_memory(
    config: SwarmConfig,
    n_controllers: int,
    trials: int,
    omegas: Sequence[float],
    min_periods: float,
    min_time: float,
    max_batch: int,
) -> None:
    """Refuse a sweep whose longest batch's traces would not fit in MEMORY_LIMIT (before anything is written)."""
    longest = _steps(min(omegas), min_periods, min_time, config.T_c)
    batch = min(max_batch, n_controllers * trials)
    need = batch * (longest + 1) * (3 * 8 + 1) + batch * config.n_robots * 2 * 8 * 4
    if need > MEMORY_LIMIT:
        raise ValueError(
            f"omegas down to {min(omegas):g} rad/s need runs of {longest:,} steps: about {need / 2**30:,.1f} GiB of traces per "
            f"batch of {batch} swarms (limit {MEMORY_LIMIT / 2**30:g} GiB); use larger --omegas or a smaller --max-batch"
        )


@dataclass
class RunPlan:
    """Every run of a sweep grouped by its number of steps (``runs``), and those not yet on disk (``todo``)."""

    runs: dict[int, list[Run]]
    todo: dict[int, list[Run]]

    @classmethod
    def make(
        cls,
        controllers: Sequence[Controller],
        omegas: Sequence[float],
        trials: int,
        min_periods: float,
        min_time: float,
        T_c: float,
        done: set[tuple[str, float, int]],
    ) -> RunPlan:
        """The plan; ``done`` holds the (controller name, omega rounded to 1e-9, trial) rows already there."""
        runs: dict[int, list[Run]] = {}
        for w in omegas:
            steps = _steps(w, min_periods, min_time, T_c)
            for c in controllers:
                for tr in range(trials):
                    runs.setdefault(steps, []).append((c, float(w), tr))
        todo = {s: [r for r in rs if (r[0].name, round(r[1], 9), r[2]) not in done] for s, rs in runs.items()}
        return cls(runs, todo)

    @property
    def n_todo(self) -> int:
        return sum(len(rs) for rs in self.todo.values())

    @property
    def n_done(self) -> int:
        return sum(len(rs) for rs in self.runs.values()) - self.n_todo

    @property
    def swarm_steps(self) -> int:
        """The swarm-steps left to simulate (what the progress bar counts)."""
        return sum(s * len(rs) for s, rs in self.todo.items())

    def batches(self, max_batch: int) -> list[Batch]:
        """The runs left, in batches of at most ``max_batch`` runs of one length, shortest first. The
        base model's runs and the policies' runs go into separate batches: a batch with a policy
        computes every swarm's observations each step, which the base model does not need."""
        return [
            (steps, part[i : i + max_batch])
            for steps, runs in sorted(self.todo.items())
            for part in ([r for r in runs if r[0].policy == "base"], [r for r in runs if r[0].policy != "base"])
            for i in range(0, len(part), max_batch)
        ]
