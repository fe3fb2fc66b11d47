"""``swarm-env`` command line: frequency-response sweeps, plots and time series of the paper."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from swarm_env.cli.render import add_render, cmd_render
from swarm_env.cli.safety import add_safety, cmd_safety
from swarm_env.cli.sweep import (
    QUICK,
    add_plot,
    add_reproduce,
    add_sweep,
    add_timeseries,
    cmd_plot,
    cmd_reproduce,
    cmd_sweep,
    cmd_timeseries,
)
from swarm_env.cli.train import add_evaluate, add_train, cmd_evaluate, cmd_train

__all__ = [
    "QUICK",
    "build_parser",
    "cmd_evaluate",
    "cmd_plot",
    "cmd_render",
    "cmd_reproduce",
    "cmd_safety",
    "cmd_sweep",
    "cmd_timeseries",
    "cmd_train",
    "main",
]


def _version() -> str:
    from swarm_env import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-env", description=__doc__)
    p.add_argument("--version", action="version", version=f"swarm-env {_version()}")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (before the command)")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (add_sweep, add_reproduce, add_plot, add_timeseries, add_safety, add_train, add_evaluate, add_render):
        add(sub)
    return p


def _rows_saved(args: argparse.Namespace) -> int:
    """Rows of results.csv in the command's output folder(s) (for the interrupt message)."""
    out = getattr(args, "out", None)
    if not out:
        return 0
    files = [Path(out) / "results.csv", *Path(out).glob("*/results.csv")] if Path(out).is_dir() else []
    return sum(max(0, len(f.read_text().splitlines()) - 1) for f in files if f.exists())


def main(argv: list[str] | None = None) -> int:
    """Run a command. Errors are one line naming the flag or file: exit 2 for bad input, 1 for a
    failure at run time; ``--debug`` (or SWARM_ENV_DEBUG=1) shows the traceback instead."""
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or bool(os.environ.get("SWARM_ENV_DEBUG"))
    prefix = f"swarm-env {args.command}: "
    try:
        return args.func(args)
    except KeyboardInterrupt:
        if debug:
            raise
        saved = _rows_saved(args)
        tail = (
            f"{saved} rows saved; rerun the same command to resume"
            if args.command in ("sweep", "reproduce")
            else "the finished controllers are saved; rerun the same command to resume"
            if args.command == "evaluate"
            else "nothing resumable"
        )
        print(f"{prefix}interrupted: {tail}", file=sys.stderr)
        return 130
    except (argparse.ArgumentTypeError, ValueError, TypeError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        if debug:
            raise
        parser.exit(2, f"{prefix}error: {exc}\n")
    except Exception as exc:  # a failure at run time: one line, the traceback with --debug
        if debug:
            raise
        print(f"{prefix}error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)", file=sys.stderr)
        return 1
    return 1
