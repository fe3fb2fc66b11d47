"""The paper's frequency-response sweep (section 4) as one batched simulation on the core.

Every (controller, omega, trial) run is one swarm of a :class:`~swarm_env.core.SwarmCore` batch:
runs of equal duration are stepped together (the periodic field takes one period per swarm, the
CBF filter one gamma per swarm), so a sweep is a handful of large batched simulations, not
thousands of small ones. Finished rows are appended to ``results.csv`` after every batch; a rerun
with the same output folder skips the rows already there.
"""

from __future__ import annotations

import json
import math
import numbers
import os
import platform
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_env import _accel
from swarm_env.config import SwarmConfig, make_layout
from swarm_env.evaluation.controllers import Controller, load_policies, resolve_controllers
from swarm_env.evaluation.results import COLUMNS, SweepResult
from swarm_env.metrics import lockin, rho_Tf, run_duration
from swarm_env.tasks import forcing_field

__all__ = ["DEFAULT_OMEGAS", "Trace", "WorkerPool", "frequency_sweep", "initial_positions", "simulate", "timeseries"]

#: A run is "fragmented" when its swarm is torn over the measurement window: the union of its r_v
#: neighbour graphs at this many evenly spaced instants of the window has more than one component,
#: i.e. some group of robots never came within r_v of the rest during the window. Its rho_Tf then
#: measures debris, not a deformation. (A swarm whose columns part while stretched and close up again
#: while squeezed is one swarm deforming, and is not fragmented.)
FRAGMENT_CHECKS = 20

#: Version of what a row's columns mean, compared when a sweep resumes into a folder: 2 = ``fragmented``
#: from the union graph over the window (version 1, before: split at any one instant).
ROWS_VERSION = 2

#: run.json keys that must match for a sweep to resume into a folder (and that the config hash covers).
_RESUME_KEYS = ("rows_version", "case", "seed", "backend", "min_periods", "min_time", "window_offset", "swarm_config")

#: Largest memory (bytes) the recorded traces of one batch may take; larger sweeps are refused up front.
MEMORY_LIMIT = 8 * 2**30

#: 15 frequencies from 0.1 to 10 rad/s, log-spaced (the paper's Figs. 5-7 span this range).
DEFAULT_OMEGAS = tuple(np.round(np.logspace(-1, 1, 15), 6))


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
    cbf_condition: str = "paper",
    check_connectivity: np.ndarray | None = None,
) -> Trace:
    """Step a batch: swarm k runs ``controllers[k]`` under the periodic field (19) of period ``periods[k]``.

    ``check_connectivity``, a (batch, steps + 1) mask, marks the instants at which each swarm's r_v
    neighbour graph is taken; ``Trace.fragmented`` says whether the union of those graphs (an edge
    where two robots were within r_v at any of the instants) has more than one component.
    ``positions0`` is (batch, robots, 2); velocities start at zero. Controllers without their own
    ``condition`` use ``cbf_condition`` ("paper", eq. 12, by default: the paper's sweep). Records rho(t) = l_y / l_x,
    the minimum inter-robot distance and the largest extent max(l_x, l_y) after every step.
    The batch runs through one :class:`~swarm_env.pipeline.SwarmPipeline`: the base-model
    controllers as residual swarms with a zero correction (exactly the paper's controller: eq. 14
    behind the filter, eq. 2 without), policies with their actions (as corrections to the base model
    for ``residual`` controllers), the filter on the swarms with a gamma.
    """
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import PeriodicTask

    bsz = len(controllers)
    field = forcing_field(config, periods, amplitude, wavelength)  # one period per swarm
    gammas = np.array([np.nan if c.gamma is None else c.gamma for c in controllers])
    is_base = np.array([c.policy == "base" or c.residual for c in controllers])  # residual: base model + action
    conditions = np.array([c.condition or cbf_condition for c in controllers], dtype=object)
    pipe = SwarmPipeline(
        config.replace(field=field),
        PeriodicTask(),
        batch_size=bsz,
        gamma=None if np.isnan(gammas).all() else gammas,
        backend=backend,
        residual=is_base,
        condition=conditions,
    )
    pipe.reset(positions=positions0)
    core = pipe.core
    groups: dict[int, tuple[Any, list[int]]] = {}  # per distinct policy object: (policy, its swarms)
    for k, c in enumerate(controllers):
        if c.policy != "base":
            groups.setdefault(id(c.policy), (c.policy, []))[1].append(k)

    T = steps + 1
    rho = np.empty((bsz, T))
    mind = np.empty((bsz, T))
    ext = np.empty((bsz, T))
    fallback = np.zeros(bsz, dtype=np.int64)
    on = pipe.filtered

    split = np.zeros(bsz, dtype=bool)
    checks = check_connectivity
    # the union of the r_v graphs over the checked instants: a (batch, N, N) mask for small swarms,
    # the neighbour list's edges for large ones (no (batch, N, N) array)
    sparse = core.sparse
    seen = None if checks is None or sparse else np.zeros((bsz, config.n_robots, config.n_robots), dtype=bool)
    seen_edges: list[tuple[np.ndarray, np.ndarray]] = []

    def record(k: int, min_distance: bool = True) -> None:
        e = _accel.extents(core.positions)
        rho[:, k] = e[:, 1] / np.maximum(e[:, 0], 1e-12)
        ext[:, k] = e.max(axis=1)
        if min_distance:
            mind[:, k] = core.min_distance()
        if checks is not None and checks[:, k].any():
            sel = checks[:, k]
            if seen is not None:
                p = core.positions[sel]
                seen[sel] |= ((p[:, :, None, :] - p[:, None, :, :]) ** 2).sum(-1) <= config.r_v**2
            else:
                from swarm_env.neighbours import edges

                ed = edges(core)
                keep = (ed.dx * ed.dx + ed.dy * ed.dy <= config.r_v**2) & sel[ed.src // config.n_robots]
                seen_edges.append((ed.src[keep], ed.dst[keep]))

    record(0)
    actions = np.zeros((bsz, config.n_robots, 2))
    # a step that computes or uses the pair summary of its start state (the base model's pair term, the
    # paper condition's kernel) hands it over in Transition.prev_pairs: then the minimum distance of state k
    # is taken from step k instead of a second pass over the pairs after step k - 1 (the same numbers)
    deferred = False
    for k in range(steps):
        if groups:
            obs = pipe.observe()
            for policy, idx in groups.values():
                a = np.asarray(policy(obs[idx]), dtype=np.float64)
                if a.shape != (len(idx), config.n_robots, 2):
                    raise ValueError(
                        f"policy {policy!r} returned actions of shape {a.shape}; expected (swarms, robots, 2) = "
                        f"{(len(idx), config.n_robots, 2)}"
                    )
                actions[idx] = a
        tr = pipe.advance(actions)
        if deferred:
            if tr.prev_pairs is None:
                raise RuntimeError("the pipeline stopped handing over the pair summary of a step's start state")
            mind[:, k] = tr.prev_pairs.min_distance
        deferred = tr.prev_pairs is not None  # the next step hands over state k + 1's
        if tr.report is not None:
            fallback[on] += tr.report.fallback.sum(axis=1)
        record(k + 1, min_distance=not deferred)
        if progress is not None:
            progress.update(bsz)
    if deferred:
        mind[:, steps] = core.min_distance()
    if checks is not None:
        checked = checks.any(axis=1)
        if seen is not None:
            from swarm_env.metrics import components

            split[checked] = components(seen[checked]) > 1
        else:
            from swarm_env.neighbours import components_from_edges

            src = np.concatenate([s for s, _ in seen_edges]) if seen_edges else np.zeros(0, np.int64)
            dst = np.concatenate([d for _, d in seen_edges]) if seen_edges else np.zeros(0, np.int64)
            split[checked] = components_from_edges(src, dst, bsz, config.n_robots)[checked] > 1
    t = np.arange(T) * config.T_c
    return Trace(t=t, rho=rho, min_distance=mind, max_extent=ext, fallback=fallback, fragmented=split)


def _numba_version() -> str | None:
    from swarm_env import _accel

    if not _accel.HAVE_NUMBA:
        return None
    import numba

    return numba.__version__


_NUMERIC = ("omega", "period", "trial", "rho_Tf", "gain", "phase", "min_distance", "max_extent", "fallback_fraction")


def _read_finished_rows(csv_path: Path) -> pd.DataFrame:
    """Rows already on disk, checked: a cut last line, rows with the wrong number of fields or a
    non-numeric value are dropped from the file (with a warning), so that they are recomputed."""
    import csv
    import io
    import warnings

    text = csv_path.read_text() if csv_path.stat().st_size else ""
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]  # cut by an interrupt
    if not lines:
        return pd.DataFrame(columns=COLUMNS)
    header = next(csv.reader([lines[0]]))
    missing = [c for c in ("controller", "omega", "trial", "rho_Tf") if c not in header]
    if missing:
        raise ValueError(f"{csv_path} has no header with the columns {missing} (not a swarm-env results.csv?)")
    good, bad = [lines[0]], 0
    for line in lines[1:]:
        fields = next(csv.reader([line]), [])
        ok = len(fields) == len(header)
        if ok:
            row = dict(zip(header, fields))
            for c in _NUMERIC:
                if c in row:
                    try:
                        float(row[c])
                    except ValueError:
                        ok = False
                        break
            ok = ok and row["rho_Tf"] != "" and row["controller"] != ""
        if ok:
            good.append(line)
        else:
            bad += 1
    if bad or len(good) != len(text.splitlines()):
        if bad:
            warnings.warn(f"{csv_path}: {bad} damaged rows dropped; they are recomputed", stacklevel=3)
        csv_path.write_text("".join(good))
    return pd.read_csv(io.StringIO("".join(good)))


def _content_hash(path: str) -> str:
    """sha256 of a saved model (a .zip, or a run folder's model, normalization and config)."""
    import hashlib

    p = Path(path)
    files = [p] if p.is_file() else [p / n for n in ("model.zip", "normalization.npz", "config.json") if (p / n).exists()]
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _lock(folder: Path) -> Any:
    """An exclusive lock on ``folder`` (released when the returned file is closed or the process ends):
    two sweeps writing into one folder would duplicate rows."""
    import fcntl

    fh = open(folder / ".sweep.lock", "w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise ValueError(f"another sweep is writing into {folder}; wait for it or use another --out folder") from None
    return fh


def _git_commit() -> str | None:
    import subprocess

    try:
        r = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None


def _policy_label(policy: Any, version: str | None = None) -> str:
    """A stable description of a policy for run.json (no memory addresses): saved models carry a
    content hash, callables the caller's ``version`` (a retrained model or a changed function must
    not resume into the old one's rows)."""
    if isinstance(policy, str):
        return policy
    if hasattr(policy, "path"):
        return f"{type(policy).__name__}({policy.path})@{_content_hash(policy.path)}"
    name = getattr(policy, "__qualname__", type(policy).__qualname__)
    return f"{name}@{version}" if version is not None else name


def _sweep_chunk(
    config: SwarmConfig,
    chunk: list[tuple[Controller, float, int]],
    steps: int,
    seed: int,
    backend: str,
    window_offset: float,
    progress: Any = None,
) -> pd.DataFrame:
    """Simulate one batch of runs of equal length and reduce every run to its result row."""
    pos0 = np.stack([initial_positions(config, seed, tr) for _, _, tr in chunk])
    periods = np.array([2 * math.pi / w for _, w, _ in chunk])
    # connectivity at 20 instants of each run's measurement window (eq. 20's [T_o - T_f/2, T_o + T_f/2])
    t_end = steps * config.T_c
    checks = np.zeros((len(chunk), steps + 1), dtype=bool)
    for k, period in enumerate(periods):
        lo = t_end - (window_offset + 1.0) * period
        instants = np.linspace(lo, lo + period, FRAGMENT_CHECKS)
        checks[k, np.clip(np.round(instants / config.T_c).astype(int), 0, steps)] = True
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


def _run_plan(controllers, omegas, trials, min_periods, min_time, T_c):
    """All runs, grouped by their number of steps."""
    plan: dict[int, list[tuple[Controller, float, int]]] = {}
    for w in omegas:
        steps = int(math.ceil(run_duration(2 * math.pi / w, min_periods, min_time) / T_c - 1e-9))
        for c in controllers:
            for tr in range(trials):
                plan.setdefault(steps, []).append((c, float(w), tr))
    return plan


class _QueueProgress:
    """A worker's progress bar: swarm-steps sent to the parent's queue about 4 times a second."""

    def __init__(self, queue: Any) -> None:
        self.queue, self.count, self.last = queue, 0, time.perf_counter()

    def update(self, n: int) -> None:
        self.count += n
        if time.perf_counter() - self.last > 0.25:
            self.flush()

    def flush(self) -> None:
        if self.count:
            self.queue.put(self.count)
            self.count, self.last = 0, time.perf_counter()


_WORKER_QUEUE: Any = None  # set in each worker process of a WorkerPool


def _worker_init(queue: Any) -> None:
    global _WORKER_QUEUE
    _WORKER_QUEUE = queue
    # one numba thread per worker: the workers already fill the cores (numba is imported after this)
    os.environ["NUMBA_NUM_THREADS"] = "1"


def _sweep_chunk_in_worker(
    config: SwarmConfig, chunk: list[tuple[Controller, float, int]], steps: int, seed: int, backend: str, window_offset: float
) -> pd.DataFrame:
    progress = _QueueProgress(_WORKER_QUEUE) if _WORKER_QUEUE is not None else None
    try:
        return _sweep_chunk(config, chunk, steps, seed, backend, window_offset, progress)
    finally:
        if progress is not None:
            progress.flush()


class WorkerPool:
    """Worker processes for :func:`frequency_sweep` (``executor=WorkerPool(2)``, or ``workers=2``):
    a ``concurrent.futures`` process pool of spawned processes (no fork of a process that may hold
    numba's threads), one numba thread each, and a queue for their progress bars. Use it as a
    context manager; one pool can serve several sweeps (the CLI runs the three cases on one).
    Leaving the ``with`` block on an error or an interrupt stops the running batches (the finished
    batches' rows are on disk)."""

    def __init__(self, workers: int = 2) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
            raise ValueError(f"workers must be an int >= 1 (worker processes), got {workers!r}")
        ctx = multiprocessing.get_context("spawn")
        self.workers = int(workers)
        self.queue: Any = ctx.Queue()
        self.executor: Any = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_worker_init, initargs=(self.queue,))

    def submit(self, fn: Any, *args: Any) -> Any:
        return self.executor.submit(fn, *args)

    def drain(self) -> int:
        """Swarm-steps the workers reported since the last call."""
        import queue as queue_mod

        n = 0
        while True:
            try:
                n += self.queue.get_nowait()
            except queue_mod.Empty:
                return n

    def close(self, failed: bool = False) -> None:
        """Shut the pool down; ``failed``: stop the running batches too."""
        if failed:
            # concurrent.futures has no public way to stop a running task: terminate the processes
            procs = getattr(self.executor, "_processes", None) or {}
            for proc in list(procs.values()):
                proc.terminate()
        self.executor.shutdown(wait=True, cancel_futures=True)
        self.queue.close()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(failed=exc_type is not None)


def _run_on_executor(executor: Any, chunks: list, args: tuple, write: Any, bar: Any) -> None:
    """Submit every batch (longest first, so that the last ones to finish are short) and write each
    batch's rows as it completes. The bar counts swarm-steps: from the workers' queue for the sweep's
    own pool, per finished batch for other executors."""
    from concurrent.futures import FIRST_COMPLETED
    from concurrent.futures import wait as cf_wait

    config, seed, backend, window_offset = args
    own_pool = executor if isinstance(executor, WorkerPool) else None
    order = sorted(chunks, key=lambda sc: -sc[0] * len(sc[1]))
    task = _sweep_chunk_in_worker if own_pool is not None else _sweep_chunk
    futures = {
        executor.submit(task, config, chunk, steps, seed, backend, window_offset): (steps, chunk) for steps, chunk in order
    }
    try:
        from distributed import Future as DaskFuture
        from distributed import as_completed as dask_as_completed  # dask futures are not concurrent.futures ones

        is_dask = bool(futures) and isinstance(next(iter(futures)), DaskFuture)
    except ImportError:
        is_dask = False
    if is_dask:
        for fut in dask_as_completed(list(futures)):
            write(fut.result())  # rows land on disk as each batch finishes, in completion order
            if bar is not None:
                steps, chunk = futures[fut]
                bar.update(steps * len(chunk))
        return
    pending = set(futures)
    try:
        while pending:
            done, pending = cf_wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            if own_pool is not None and bar is not None:
                bar.update(own_pool.drain())
            for fut in done:
                write(fut.result())
                if own_pool is None and bar is not None:
                    steps, chunk = futures[fut]
                    bar.update(steps * len(chunk))
        if own_pool is not None and bar is not None:
            time.sleep(0.05)  # the workers' last counts are in flight
            bar.update(own_pool.drain())
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise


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
    cbf_condition: str = "paper",
    **config_overrides: Any,
) -> SweepResult:
    """Measure rho_Tf (eq. 20), the lock-in gain/phase and the minimum distance over a frequency grid.

    Args:
        controllers: {name: spec} (see :func:`~swarm_env.evaluation.controllers.resolve_controllers`);
            default: the paper's suite, no CBF plus gamma in {0.1, 0.5, 1, 5, 10, 20, 100}.
        case: the paper's case 1, 2 or 3, or a SwarmConfig.
        omegas: forcing frequencies 2 pi / T_f in rad/s.
        trials: random initial perturbations per (controller, omega); trial k uses the same initial
            state for every controller and omega.
        seed: base seed; the sweep is reproducible from it.
        out: folder for results.csv (appended after every batch: an interrupted sweep resumes and
            skips finished rows) and run.json (configuration and package version).
        backend: CBF backend ("exact" or "cvxpy").
        min_periods, min_time: each run lasts max(min_periods T_f, min_time) seconds.
        max_batch: largest number of swarms simulated together.
        progress: show a tqdm progress bar (counted in swarm-steps).
        window_offset: where eq. (20)'s observation window sits, in forcing periods before the last
            one: 0 (default) is the run's last full period, T_o = t_end - T_f/2; k moves the window
            k periods earlier, T_o = t_end - (k + 1/2) T_f (an alternative reading of "T_o after the
            transients"; the run must be long enough).
        cbf_condition: the CBF condition of the controllers that do not set their own: "paper"
            (eq. 12, default: the paper's sweep) or "sampled" (exact under the zero-order hold).
            Recorded per row in the ``condition`` column.
        executor: run the batches as tasks of an executor with ``submit`` (a ``dask.distributed.Client``,
            a ``concurrent.futures`` pool) instead of one after another; rows are written as tasks finish,
            so resume works the same. Controllers' policies must then be picklable.
        workers: run the batches in this many worker processes (a process pool of the sweep's own,
            one numba thread each; 1, the default, runs them here). Every run is simulated on its own,
            so the rows are the same bits either way; they land on disk in completion order.
            Not with ``executor``.
        **config_overrides: SwarmConfig fields (e.g. eta=10.0).

    The swarm is driven by the periodic field (19) with the configuration's amplitude and wavelength
    (``field="periodic"`` or a :class:`~swarm_env.fields.PeriodicField`); only its period changes
    between runs. Resuming into ``out`` refuses a different configuration (and says what differs).

    Returns:
        A :class:`~swarm_env.evaluation.results.SweepResult` with every row (including rows found on
        disk) and the run's configuration.

    Example:
        >>> from swarm_env.evaluation import frequency_sweep, paper_controllers
        >>> res = frequency_sweep(paper_controllers([None, 5.0]), case=1, omegas=[3.0], trials=1,
        ...                       progress=False, min_time=3.0)
        >>> [r.name for r in res]
        ['none', 'gamma=5']
        >>> bool(res["gamma=5"].min_distance[0] >= 0.8 - 1e-3)
        True
    """
    from swarm_env import __version__

    if isinstance(trials, bool) or not isinstance(trials, numbers.Integral) or trials < 1:
        raise ValueError(f"trials must be an int >= 1, got {trials!r}")
    trials = int(trials)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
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
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise ValueError(f"workers must be an int >= 1 (worker processes), got {workers!r}")
    if workers > 1 and executor is not None:
        raise ValueError("give workers or an executor, not both (the executor decides where batches run)")
    if isinstance(case, SwarmConfig):
        config = case.replace(**config_overrides) if config_overrides else case
        case_id = None
    else:
        config = SwarmConfig.paper_case(case, **config_overrides)
        case_id = case
    forcing_field(config, [1.0])  # fails early if the configured field is not periodic
    if cbf_condition not in ("paper", "sampled"):
        raise ValueError(f"cbf_condition must be 'paper' or 'sampled', got {cbf_condition!r}")
    ctrls = [
        replace(c, condition=c.condition or cbf_condition) if c.gamma is not None else c
        for c in load_policies(resolve_controllers(controllers))
    ]
    run_info = {
        "package": "swarm-env",
        "version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": _numba_version(),
        "command": " ".join(sys.argv),
        "case": case_id,
        "seed": seed,
        "trials": trials,
        "omegas": omegas,
        "backend": backend,
        "min_periods": min_periods,
        "min_time": min_time,
        "window_offset": window_offset,
        "controllers": [
            {
                "name": c.name,
                "gamma": c.gamma,
                "condition": c.condition,
                "residual": c.residual,
                "policy": _policy_label(c.policy, c.version),
            }
            for c in ctrls
        ],
        "r_s": config.r_s,
        "overrides": {k: (repr(v) if k in ("obstacles", "field") else v) for k, v in config_overrides.items()},
        "swarm_config": {k: (repr(v) if k in ("obstacles", "field", "reward") else v) for k, v in asdict(config).items()},
        "git_commit": _git_commit(),
        "rows_version": ROWS_VERSION,
    }
    import hashlib

    run_info["config_hash"] = hashlib.sha256(
        json.dumps([run_info[k] for k in _RESUME_KEYS],
                   default=str, sort_keys=True).encode()
    ).hexdigest()[:16]  # fmt: skip
    # the traces of one batch must fit in memory: check before anything is written
    longest = int(math.ceil(run_duration(2 * math.pi / min(omegas), min_periods, min_time) / config.T_c - 1e-9))
    batch = min(max_batch, len(ctrls) * trials)
    need = batch * (longest + 1) * (3 * 8 + 1) + batch * config.n_robots * 2 * 8 * 4
    if need > MEMORY_LIMIT:
        raise ValueError(
            f"omegas down to {min(omegas):g} rad/s need runs of {longest:,} steps: about {need / 2**30:,.1f} GiB of traces per "
            f"batch of {batch} swarms (limit {MEMORY_LIMIT / 2**30:g} GiB); use larger --omegas or a smaller --max-batch"
        )
    done: set[tuple[str, float, int]] = set()
    resumed: dict[str, Any] = {}
    csv_path = None
    existing = pd.DataFrame(columns=COLUMNS)
    lock = None
    if out is not None:
        out = Path(out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"out {out} is a file, not a folder")
        out.mkdir(parents=True, exist_ok=True)
        csv_path = out / "results.csv"
        json_path = out / "run.json"
        lock = _lock(out)
        try:  # a refused resume must not keep the folder's lock file open
            if not json_path.exists() and csv_path.exists() and csv_path.stat().st_size:
                raise ValueError(
                    f"{out} holds a results.csv without run.json: its rows' configuration is unknown, so they cannot be "
                    "resumed; use another --out folder (or restore run.json)"
                )
            if json_path.exists():
                try:
                    prev = json.loads(json_path.read_text())
                except json.JSONDecodeError as exc:
                    raise ValueError(f"{json_path} is not valid JSON ({exc}); use another --out folder") from None
                if not isinstance(prev, dict):
                    raise ValueError(f"{json_path} is not a swarm-env run.json (not a JSON object); use another --out folder")
                keys = _RESUME_KEYS
                prev.setdefault("window_offset", 0.0)  # folders written before the option existed
                prev.setdefault("rows_version", 1)
                if isinstance(prev.get("swarm_config"), dict):  # ... or before a SwarmConfig field existed: its default
                    defaults = json.loads(json.dumps(asdict(SwarmConfig()), default=str))
                    for f in ("layout_center",):
                        prev["swarm_config"].setdefault(f, defaults[f])
                differ = [k for k in keys if prev.get(k) != json.loads(json.dumps(run_info[k], default=str))]
                if differ:
                    detail = "; ".join(f"{k}: {prev.get(k)!r} there, {run_info[k]!r} now" for k in differ if k != "swarm_config")
                    if "rows_version" in differ:
                        detail += " (its rows come from a swarm-env whose columns meant something else)"
                    if "swarm_config" in differ:
                        new = json.loads(json.dumps(run_info["swarm_config"], default=str))
                        old = prev.get("swarm_config") or {}
                        detail += "; " + ", ".join(
                            f"{f}: {old.get(f)!r} there, {new.get(f)!r} now" for f in new if old.get(f) != new.get(f)
                        )
                    raise ValueError(
                        f"{out} holds a sweep with another configuration ({detail.strip('; ')}); use another --out folder"
                    )
                # rows are keyed by controller name: a name reused for another controller must not resume
                before = {c["name"]: (c.get("gamma"), c.get("condition"), c.get("policy")) for c in prev.get("controllers", [])}
                for c, ctrl in zip(run_info["controllers"], ctrls):
                    if c["name"] in before and before[c["name"]] != (c["gamma"], c["condition"], c["policy"]):
                        raise ValueError(
                            f"{out} holds rows of a different controller named {c['name']!r} "
                            f"(gamma, condition, policy) = {before[c['name']]}; now {(c['gamma'], c['condition'], c['policy'])}; "
                            "rename it or use another --out folder"
                        )
                    if (
                        c["name"] in before
                        and callable(ctrl.policy)
                        and not hasattr(ctrl.policy, "path")
                        and ctrl.version is None
                    ):
                        raise ValueError(
                            f"{out} holds rows of the Python controller {c['name']!r}, and its code may have changed: give it a "
                            "version= (Controller(..., version='...')) to resume, or use another --out folder"
                        )
                merged = {c["name"]: c for c in prev.get("controllers", [])}
                merged.update({c["name"]: c for c in run_info["controllers"]})
                run_info["controllers"] = list(merged.values())
                # the folder's provenance stays that of the run that created it; every later run that adds
                # rows is appended to "resumed"; trials and omegas describe every row the folder holds
                resumed = {k: run_info[k] for k in ("git_commit", "command", "version", "trials", "omegas")}
                for k in ("git_commit", "command", "version"):
                    run_info[k] = prev.get(k, run_info[k])
                prev_trials = prev.get("trials")
                if isinstance(prev_trials, int) and not isinstance(prev_trials, bool):
                    run_info["trials"] = max(prev_trials, trials)
                prev_omegas = prev.get("omegas")
                if isinstance(prev_omegas, list) and all(isinstance(w, int | float) for w in prev_omegas):
                    run_info["omegas"] = sorted({*map(float, prev_omegas), *omegas})
                run_info["resumed"] = list(prev.get("resumed", [])) if isinstance(prev.get("resumed"), list) else []
            json_path.write_text(json.dumps(run_info, indent=1, default=str))
            if csv_path.exists():
                existing = _read_finished_rows(csv_path)
                done = {(r.controller, round(float(r.omega), 9), int(r.trial)) for r in existing.itertuples()}
        except BaseException:
            lock.close()
            raise

    plan = _run_plan(ctrls, omegas, trials, min_periods, min_time, config.T_c)
    todo = {s: [r for r in runs if (r[0].name, round(r[1], 9), r[2]) not in done] for s, runs in plan.items()}
    total = sum(s * len(runs) for s, runs in todo.items())
    n_todo = sum(len(runs) for runs in todo.values())
    n_done = sum(len(runs) for runs in plan.values()) - n_todo
    if progress and n_done:
        print(f"{out}: {n_done} of the plan's rows are already there, running the other {n_todo}", file=sys.stderr)
    bar = None
    if progress and total:
        from tqdm.auto import tqdm

        interactive = sys.stderr.isatty()  # in logs (CI, nohup) redraw rarely instead of thousands of lines
        bar = tqdm(
            total=total,
            unit="swarm-step",
            unit_scale=True,
            desc=f"sweep case {case_id or 'custom'}",
            mininterval=0.2 if interactive else 15.0,
        )
    rows = [existing] if len(existing) else []
    t_start = time.perf_counter()
    # the base model's runs and the policies' runs go into separate batches: a batch with a policy
    # computes every swarm's observations each step, which the base model does not need
    chunks = [
        (steps, part[i : i + max_batch])
        for steps, runs in sorted(todo.items())
        for part in ([r for r in runs if r[0].policy == "base"], [r for r in runs if r[0].policy != "base"])
        for i in range(0, len(part), max_batch)
    ]

    def write(df: pd.DataFrame) -> None:
        if csv_path is not None:  # one write + fsync per batch: an interrupt loses at most the running batch
            header = not csv_path.exists() or csv_path.stat().st_size == 0
            with open(csv_path, "a", newline="") as fh:
                fh.write(df.to_csv(header=header, index=False))
                fh.flush()
                os.fsync(fh.fileno())
        rows.append(df)

    own_pool = None
    if executor is None and workers > 1 and len(chunks) > 1:
        own_pool = executor = WorkerPool(min(workers, len(chunks)))
    try:
        if executor is None:
            for steps, chunk in chunks:
                write(_sweep_chunk(config, chunk, steps, seed, backend, window_offset, bar))
        else:
            _run_on_executor(executor, chunks, (config, seed, backend, window_offset), write, bar)
    except BaseException:
        if own_pool is not None:
            own_pool.close(failed=True)
            own_pool = None
        raise
    finally:
        if own_pool is not None:
            own_pool.close()
    if bar is not None:
        bar.close()
    run_info["last_run_wall_time_s"] = time.perf_counter() - t_start
    if out is not None and total and "resumed" in run_info:
        run_info["resumed"].append({**resumed, "rows": sum(len(runs) for runs in todo.values())})
    if out is not None:
        (Path(out) / "run.json").write_text(json.dumps(run_info, indent=1, default=str))
    if lock is not None:
        lock.close()
    all_rows = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=COLUMNS)
    return SweepResult(all_rows, run_info)


def timeseries(
    controllers: Mapping[str, Any] | Sequence[Controller] | None = None,
    case: int | SwarmConfig = 1,
    period: float = 8.0,
    duration: float | None = None,
    trial: int = 0,
    seed: int = 0,
    backend: str = "exact",
    cbf_condition: str = "paper",
    **config_overrides: Any,
) -> pd.DataFrame:
    """Time-domain runs (the paper's Figs. 3-4): rho(t) and the minimum distance for every controller
    at one forcing period; returns a long DataFrame (controller, gamma, t, rho, min_distance)."""
    config = (
        case.replace(**config_overrides) if isinstance(case, SwarmConfig) else SwarmConfig.paper_case(case, **config_overrides)
    )
    ctrls = load_policies(resolve_controllers(controllers))
    duration = run_duration(period) if duration is None else float(duration)
    steps = int(math.ceil(duration / config.T_c - 1e-9))
    pos0 = np.broadcast_to(initial_positions(config, seed, trial), (len(ctrls), config.n_robots, 2))
    trace = simulate(config, ctrls, np.full(len(ctrls), period), pos0, steps, backend=backend, cbf_condition=cbf_condition)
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
