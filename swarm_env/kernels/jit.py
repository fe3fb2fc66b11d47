"""How the kernels are compiled: numba is imported on first use, never with the package.

:data:`HAVE_NUMBA` only checks that numba is installed (and not refused by
``SWARM_ENV_DISABLE_NUMBA``). Each kernel module keeps its loop functions as plain Python and compiles
them in a ``functools.cache``'d function the first time an entry point needs them; numba resolves the
helpers a kernel calls through the module's globals at compile time, so those functions bind their
helpers' dispatchers into the globals before compiling the callers.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import types
from collections.abc import Callable
from typing import Any

#: numba is installed and not refused by ``SWARM_ENV_DISABLE_NUMBA`` (checked without importing it).
HAVE_NUMBA = not os.environ.get("SWARM_ENV_DISABLE_NUMBA") and importlib.util.find_spec("numba") is not None

#: Below this many robots per call the serial build runs: numba's thread pool costs more than it
#: saves on small batches, and oversubscribed cores (e.g. pytest-xdist workers) make it far worse.
PARALLEL_MIN_ROBOTS = 4096

__all__ = ["HAVE_NUMBA", "PARALLEL_MIN_ROBOTS", "inline", "jit_variants", "load_numba", "one_thread", "pick"]


def load_numba() -> Any:
    """Import numba; returns the module."""
    import numba

    return numba


def bind_prange(module_globals: dict[str, Any]) -> Any:
    """Point a kernel module's ``prange`` (``range`` until then) at ``numba.prange``; returns numba."""
    numba = load_numba()
    module_globals["prange"] = numba.prange
    return numba


def inline(func: Callable[..., Any]) -> Any:
    """A helper compiled to be inlined into the kernels that call it.

    Inlined, a helper that takes arrays costs no call and no reference counting of its array
    arguments (atomic increments and decrements on every call), which in the per-robot loops is a
    large part of the time.
    """
    return load_numba().njit(cache=True, inline="always")(func)


def jit_variants(func: Callable[..., Any]) -> tuple[Any, Any]:
    """(parallel, serial) numba dispatchers of one loop function, each with its own on-disk cache.

    numba's cache is keyed by the function's qualified name and signature, not by ``parallel``: two
    dispatchers of the same function would load each other's machine code (the parallel one then runs
    serially). Each variant is therefore a copy of the function under its own ``__qualname__``.
    """
    numba = load_numba()
    out = []
    for parallel in (True, False):
        f = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
        f.__qualname__ = f"{func.__qualname__}_{'parallel' if parallel else 'serial'}"
        out.append(numba.njit(parallel=parallel, cache=True)(f))
    return out[0], out[1]


def pick(variants: tuple[Any, Any], n_robots: int, prefer_parallel: bool = False) -> Any:
    """The parallel build for :data:`PARALLEL_MIN_ROBOTS` robots or more (or ``prefer_parallel``), else the serial one."""
    return variants[0] if prefer_parallel or n_robots >= PARALLEL_MIN_ROBOTS else variants[1]


@functools.cache
def one_thread() -> bool:
    """Whether one numba thread was asked for explicitly (``NUMBA_NUM_THREADS=1``, as the sweep's workers do).

    Not a one-core machine's default: callers that use the filter from several Python threads keep
    the serial build on small batches there. A ``numba.set_num_threads(1)`` at run time is not seen.
    """
    numba = load_numba()
    return os.environ.get("NUMBA_NUM_THREADS", "").strip() == "1" and bool(numba.config.NUMBA_NUM_THREADS == 1)
