"""The paper's frequency-response sweep (section 4) as one batched simulation on the core.

Every (controller, omega, trial) run is one swarm of a :class:`~swarm_env.core.SwarmCore` batch:
runs of equal duration are stepped together, so a sweep is a handful of large batched simulations,
not thousands of small ones. Finished rows are appended to ``results.csv`` after every batch; a
rerun with the same output folder skips the rows already there.

The modules, each with one job: :mod:`.plan` (the arguments checked, the runs, their batches and
the memory they need), :mod:`.store` (the output folder: lock, run.json, resume checks,
results.csv), :mod:`.execute` (where the batches run: here, on a :class:`WorkerPool`, on any
executor) and :mod:`.simulate` (a batch stepped, and reduced to result rows);
:func:`frequency_sweep` composes them.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_env.config import SwarmConfig
from swarm_env.control import take_former_name
from swarm_env.evaluation.results import SweepResult
from swarm_env.evaluation.sweep.execute import BatchSettings, WorkerPool, run_batches
from swarm_env.evaluation.sweep.plan import (
    DEFAULT_OMEGAS,
    MEMORY_LIMIT,
    RunPlan,
    check_arguments,
    check_memory,
    resolve_case,
    sweep_controllers,
)

# the package's ``simulate`` is the function (this import binds it over the module of the same name)
from swarm_env.evaluation.sweep.simulation import FRAGMENT_CHECKS, Trace, initial_positions, simulate, timeseries
from swarm_env.evaluation.sweep.store import ROWS_VERSION, RunStore, provenance
from swarm_env.evaluation.sweep.store import _lock as _lock  # the tests hold a folder's lock with it
from swarm_env.policies import Controller

__all__ = [
    "DEFAULT_OMEGAS",
    "FRAGMENT_CHECKS",
    "MEMORY_LIMIT",
    "ROWS_VERSION",
    "RunStore",
    "Trace",
    "WorkerPool",
    "frequency_sweep",
    "initial_positions",
    "simulate",
    "timeseries",
]


def _progress_bar(total: int, case_id: int | None) -> Any:
    """A tqdm bar counting swarm-steps, as a context that closes it, also on an interrupt (so it is not
    redrawn after the caller's message); a context giving None when there is nothing to show."""
    if not total:
        return contextlib.nullcontext(None)
    import sys

    from tqdm.auto import tqdm

    interactive = sys.stderr.isatty()  # in logs (CI, nohup) redraw rarely instead of thousands of lines
    return tqdm(
        total=total,
        unit="swarm-step",
        unit_scale=True,
        desc=f"sweep case {case_id or 'custom'}",
        mininterval=0.2 if interactive else 15.0,
    )


def frequency_sweep(
    controllers: Mapping[str, Any] | Sequence[Controller] | None = None,
    case: int | SwarmConfig = 1,
    omegas: Sequence[float] = DEFAULT_OMEGAS,
    trials: int = 20,
    seed: int = 0,
    *,
    out: str | Path | None = None,
    backend: str = "exact",
    min_periods: float = 3.0,
    min_time: float = 30.0,
    max_batch: int = 1024,
    progress: bool = True,
    window_offset: float = 0.0,
    executor: Any = None,
    workers: int = 1,
    condition: str = "paper",
    **config_overrides: Any,
) -> SweepResult:
    """Measure rho_Tf (eq. 20), the lock-in gain/phase and the minimum distance over a frequency grid.

    Args:
        controllers: {name: spec} (see :func:`~swarm_env.policies.resolve_controllers`);
            default: the paper's suite, no CBF plus gamma in {0.1, 0.5, 1, 5, 10, 20, 100}.
        case: the paper's case 1, 2 or 3, or a SwarmConfig.
        omegas: forcing frequencies 2 pi / T_f in rad/s.
        trials: random initial perturbations per (controller, omega); trial k uses the same initial
            state for every controller and omega.
        seed: base seed; the sweep is reproducible from it.
        out: folder for results.csv (appended after every batch: an interrupted sweep resumes) and run.json.
        backend: CBF backend ("exact" or "cvxpy").
        min_periods, min_time: each run lasts max(min_periods T_f, min_time) seconds.
        max_batch: largest number of swarms simulated together.
        progress: show a tqdm progress bar (counted in swarm-steps).
        window_offset: where eq. (20)'s observation window sits, in forcing periods before the last
            one: 0 (default) is the run's last full period, T_o = t_end - T_f/2; k moves the window
            k periods earlier, T_o = t_end - (k + 1/2) T_f (an alternative reading of "T_o after the
            transients"; the run must be long enough).
        condition: the CBF condition of the controllers that do not set their own (the rows' ``condition``):
            "paper" (eq. 12, default: the paper's sweep) or "sampled" (exact under the zero-order hold).
        executor: run the batches as tasks of an executor with ``submit`` (a ``dask.distributed.Client``,
            a ``concurrent.futures`` pool) instead of one after another; rows are written as tasks finish,
            so resume works the same. Controllers' policies must then be picklable.
        workers: run the batches in this many worker processes (a process pool of the sweep's own,
            one numba thread each; 1, the default, runs them here). Every run is simulated on its own,
            so the rows are the same bits either way; they land on disk in completion order.
            Not with ``executor``.
        **config_overrides: SwarmConfig fields (e.g. eta=10.0).

    The periodic field (19) of the configuration drives the swarm (its amplitude and wavelength); only its period
    changes between runs. Resuming into ``out`` refuses a different configuration, saying what differs.

    Returns a :class:`~swarm_env.evaluation.results.SweepResult`: every row (also those found on disk), the configuration.

    Example:
        >>> from swarm_env.evaluation import frequency_sweep, paper_controllers
        >>> res = frequency_sweep(paper_controllers([None, 5.0]), case=1, omegas=[3.0], trials=1,
        ...                       progress=False, min_time=3.0)
        >>> [r.name for r in res]
        ['none', 'gamma=5']
        >>> bool(res["gamma=5"].min_distance[0] >= 0.8 - 1e-3)
        True
    """
    condition = take_former_name("frequency_sweep", config_overrides, "condition", condition)  # its former name
    trials, omegas = check_arguments(trials, seed, backend, omegas, window_offset, min_periods, max_batch, workers, executor)
    config, case_id = resolve_case(case, config_overrides, condition)
    ctrls = sweep_controllers(controllers, condition)
    info = provenance(config, config_overrides, ctrls, case_id, seed=seed, trials=trials, omegas=omegas, backend=backend,
                      min_periods=min_periods, min_time=min_time, window_offset=window_offset)  # fmt: skip
    check_memory(config, len(ctrls), trials, omegas, min_periods, min_time, max_batch)  # before anything is written
    with RunStore(out).open(info, ctrls) as store:
        plan = RunPlan.make(ctrls, omegas, trials, min_periods, min_time, config.T_c, store.done)
        if progress:
            store.say_resumed(plan.n_done, plan.n_todo)
        t_start = time.perf_counter()
        with _progress_bar(plan.swarm_steps if progress else 0, case_id) as bar:
            settings = BatchSettings(config, seed, backend, window_offset)
            run_batches(plan.batches(max_batch), settings, store.append, bar, executor=executor, workers=workers)
        store.finish(time.perf_counter() - t_start, rows_added=plan.n_todo if plan.swarm_steps else 0)
    return SweepResult(store.rows(), store.info)
