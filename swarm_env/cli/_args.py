"""Argument checks shared by the ``swarm-env`` commands, and the one-line notice of a first numba compile."""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
from pathlib import Path

import numpy as np


def gammas(values: list[str], flag: str = "--gammas") -> list[float | None]:
    """CBF gammas from the command line: numbers > 0, or 'none' (also 'off', 'nocbf') for no filter."""
    out: list[float | None] = []
    for v in values:
        if v.lower() in ("none", "off", "nocbf"):
            out.append(None)
            continue
        try:
            g = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} takes numbers > 0 or 'none', got {v!r}") from None
        if not (np.isfinite(g) and g > 0):
            raise argparse.ArgumentTypeError(f"{flag} takes numbers > 0 or 'none', got {v!r}")
        out.append(g)
    return out


def gamma_or_none(value: str, flag: str = "--gamma") -> float | None:
    (g,) = gammas([value], flag)
    return g


def positive_floats(values: list[str], name: str) -> list[float]:
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} takes positive numbers, got {values!r}") from None
    if not out or any(not (np.isfinite(v) and v > 0) for v in out):
        raise argparse.ArgumentTypeError(f"{name} takes positive numbers, got {values!r}")
    return out


def workers(args: argparse.Namespace) -> int:
    """--workers: an int >= 1, default the cores this process may use (1 with --scheduler, whose cluster has its own)."""
    if args.workers is None:
        if getattr(args, "scheduler", None):
            return 1
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if args.workers < 1:
        raise argparse.ArgumentTypeError(f"--workers must be >= 1 (worker processes), got {args.workers}")
    if getattr(args, "scheduler", None) and args.workers > 1:
        raise argparse.ArgumentTypeError("give --workers or --scheduler, not both (the Dask cluster has its own workers)")
    return int(args.workers)


#: What a first run with an empty numba cache costs, said before it starts (seconds, rounded; see docs/performance.md).
COMPILE_SECONDS = 17
_announced = False


def _cache_roots() -> list[Path]:
    """Where numba keeps this package's compiled kernels: NUMBA_CACHE_DIR if set, else next to the sources
    (``__pycache__``) or, where those are read-only, the user's cache folder."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return [Path(os.environ["NUMBA_CACHE_DIR"])]
    roots = [Path(__file__).resolve().parent.parent]
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    roots.append(Path(xdg) / "numba")
    return roots


def kernels_cached() -> bool | None:
    """Whether numba's disk cache holds any of this package's kernels (None: numba not installed or disabled)."""
    if os.environ.get("SWARM_ENV_DISABLE_NUMBA") or importlib.util.find_spec("numba") is None:
        return None
    package = Path(__file__).resolve().parent.parent.name
    for root in _cache_roots():
        if root.is_dir() and any(package in p.parts for p in root.rglob("*.nbi")):
            return True
    return False


def announce_compile() -> bool:
    """Say on one line of stderr that numba is about to compile, if its cache has none of the kernels yet.

    Called by each command that steps the simulator, after its arguments and outputs are checked and
    before its progress bar starts; once per process. Returns whether it printed.
    """
    global _announced
    if _announced:
        return False
    _announced = True  # checked once per process: later commands in it find the kernels compiled
    if kernels_cached() is not False:
        return False
    print(f"compiling numba kernels (once per install, ~{COMPILE_SECONDS} s)...", file=sys.stderr, flush=True)
    return True
