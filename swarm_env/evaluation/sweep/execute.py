"""Where a sweep's batches run: one after another in this process, on the sweep's own
:class:`WorkerPool` of spawned processes, or as tasks of any executor with ``submit`` (a
``concurrent.futures`` pool, a ``dask.distributed.Client``). Every run is simulated on its own,
so the rows are the same bits wherever they run; they are written as their batches finish."""

from __future__ import annotations

import numbers
import os
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import pandas as pd

from swarm_env.config import SwarmConfig
from swarm_env.evaluation.sweep.simulation import Run, _sweep_chunk

__all__ = ["BatchSettings", "WorkerPool", "run_batches"]


class BatchSettings(NamedTuple):
    """What every batch of a sweep shares (the arguments of ``_sweep_chunk`` besides its runs)."""

    config: SwarmConfig
    seed: int
    backend: str
    window_offset: float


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
    config: SwarmConfig, chunk: list[Run], steps: int, seed: int, backend: str, window_offset: float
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


Write = Callable[[pd.DataFrame], None]


def _run_on_dask(futures: dict[Any, tuple[int, list[Run]]], write: Write, bar: Any) -> None:
    """Write each dask task's rows as it finishes (dask futures are not concurrent.futures ones)."""
    from distributed import as_completed as dask_as_completed

    for fut in dask_as_completed(list(futures)):
        write(fut.result())  # rows land on disk as each batch finishes, in completion order
        if bar is not None:
            steps, chunk = futures[fut]
            bar.update(steps * len(chunk))


def _is_dask(futures: dict[Any, Any]) -> bool:
    try:
        from distributed import Future as DaskFuture
    except ImportError:
        return False
    return bool(futures) and isinstance(next(iter(futures)), DaskFuture)


def _run_on_executor(executor: Any, chunks: Sequence[tuple[int, list[Run]]], args: tuple, write: Write, bar: Any) -> None:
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
    if _is_dask(futures):
        _run_on_dask(futures, write, bar)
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


def run_batches(
    batches: Sequence[tuple[int, list[Run]]],
    settings: BatchSettings,
    write: Write,
    bar: Any = None,
    *,
    executor: Any = None,
    workers: int = 1,
) -> None:
    """Simulate every batch and ``write`` its rows: here (no ``executor``, ``workers`` 1), on a
    WorkerPool of ``workers`` processes the sweep starts and stops, or on ``executor``."""
    own_pool = None
    if executor is None and workers > 1 and len(batches) > 1:
        own_pool = executor = WorkerPool(min(workers, len(batches)))
    try:
        if executor is None:
            for steps, chunk in batches:
                write(_sweep_chunk(settings.config, chunk, steps, settings.seed, settings.backend, settings.window_offset, bar))
        else:
            _run_on_executor(executor, batches, tuple(settings), write, bar)
    except BaseException:
        if own_pool is not None:
            own_pool.close(failed=True)
            own_pool = None
        raise
    finally:
        if own_pool is not None:
            own_pool.close()
