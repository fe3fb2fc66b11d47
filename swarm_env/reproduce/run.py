"""Running the plan: every sweep of :data:`~swarm_env.reproduce.plan.SWEEPS` and the time series
into one output folder, then the report once every experiment has data.

Finished rows are kept and skipped (each sweep resumes from its folder, keyed on its run.json), and
the output is checked before anything runs (:func:`check_output`), so an interrupted run continues
where it stopped and a quick run never mixes with a full one.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_env.evaluation.sweep import timeseries
from swarm_env.reproduce.plan import SWEEPS, TIMESERIES_PERIODS, timeseries_controllers
from swarm_env.reproduce.report import write_report

__all__ = ["check_output", "reproduce", "run_timeseries"]


def run_timeseries(root: Path) -> pd.DataFrame:
    """Figs. 3-4's time series (Case 1, trial 0): full series to ``root/timeseries/`` (regenerable,
    kept out of git) and a per-controller summary to ``root/timeseries_summary.csv`` (what the report reads)."""
    (root / "timeseries").mkdir(parents=True, exist_ok=True)
    summary = []
    for period in TIMESERIES_PERIODS:
        df = timeseries(timeseries_controllers(), case=1, period=period, trial=0, seed=0)
        df.to_csv(root / "timeseries" / f"case1_T{period:g}.csv", index=False)
        for name, g in df.groupby("controller", sort=False):
            late = g[g["t"] >= g["t"].max() - 10.0]
            i_min = int(np.argmin(g["min_distance"].to_numpy()))
            summary.append(
                {
                    "period": period,
                    "controller": name,
                    "rho0": g["rho"].iloc[0],
                    "rho_mean_last10s": late["rho"].mean(),
                    "rho_min_last10s": late["rho"].min(),
                    "rho_max_last10s": late["rho"].max(),
                    "min_distance": g["min_distance"].min(),
                    "t_of_min_distance": g["t"].iloc[i_min],
                }
            )
    out = pd.DataFrame(summary)
    out.to_csv(root / "timeseries_summary.csv", index=False, float_format="%.6f")
    return out


def reproduce(
    out: str | Path,
    quick: bool = False,
    only: Sequence[str] | None = None,
    progress: bool = True,
    max_batch: int = 1024,
    report: str | Path | None = None,
    log: Callable[[str], None] = print,
    executor: Any = None,
) -> Path | None:
    """Run every sweep of :data:`SWEEPS` (or those in ``only``; "timeseries" for Figs. 3-4) into
    ``out``, then write the report once every experiment has data. ``executor`` (e.g. a
    :class:`~swarm_env.evaluation.WorkerPool`) runs the sweeps' batches, as in :func:`frequency_sweep`.

    Finished rows are kept and skipped (each sweep resumes from its folder), so an interrupted run
    continues where it stopped. Returns the report's path (default ``out/report.md``), or None when
    some experiment has not run yet.
    """
    root = Path(out)
    names = list(SWEEPS) if only is None else [n for n in only if n != "timeseries"]
    unknown = [n for n in names if n not in SWEEPS]
    if unknown:
        raise ValueError(f"--only: unknown experiment(s) {unknown}; choose from {', '.join(SWEEPS)}, timeseries")
    path = Path(report) if report is not None else root / "report.md"
    check_output(root, path, quick)
    root.mkdir(parents=True, exist_ok=True)
    marker = root / "reproduce.json"
    if not marker.exists():
        marker.write_text(json.dumps({"quick": quick}) + "\n")
    timings_path = root / "timings.json"
    timings = json.loads(timings_path.read_text()) if timings_path.exists() else {}
    for k, name in enumerate(names, 1):
        sweep = SWEEPS[name]
        omegas, trials = sweep.design(quick)
        log(f"[{k}/{len(names)}] {name}: case {sweep.case} {dict(sweep.overrides) or ''} {len(omegas)} omegas x {trials} trials")
        csv_path = root / name / "results.csv"
        before = max(0, len(csv_path.read_text().splitlines()) - 1) if csv_path.exists() else 0
        res = sweep.run(root, quick=quick, progress=progress, max_batch=max_batch, executor=executor)
        if len(res.rows) > before:  # a sweep with nothing left to do keeps the time of the run that computed its rows
            timings[name] = {
                "wall_time_s": round(res.config.get("last_run_wall_time_s", 0.0), 2),
                "rows_computed": len(res.rows) - before,
                "load_average": _loadavg(),
            }
        timings_path.write_text(json.dumps(timings, indent=1, sort_keys=True))
    if only is None or "timeseries" in (only or ()):
        t0 = time.perf_counter()
        run_timeseries(root)
        timings["timeseries"] = {"wall_time_s": round(time.perf_counter() - t0, 1), "load_average": _loadavg()}
        timings_path.write_text(json.dumps(timings, indent=1, sort_keys=True))
    missing = [n for n in SWEEPS if not (root / n / "results.csv").exists()]
    if not (root / "timeseries_summary.csv").exists():
        missing.append("timeseries")
    if missing:
        log(f"no report yet: it needs every experiment, and {', '.join(missing)} have not run (rerun without --only)")
        return None
    write_report(root, path, quick=quick)
    log(f"report -> {path}")
    return path


def check_output(root: Path, report: Path, quick: bool) -> None:
    """Refuse, before anything runs or is written, an output that would lose data or mix designs:
    ``root`` not a folder; a report path that is not a new or existing ``.md`` file in a folder; a
    quick run into a full reproduction's folder or the reverse (the report and figures would be
    redrawn from the other design); a sweep folder whose run.json is damaged or missing."""
    if root.exists() and not root.is_dir():
        raise ValueError(f"--out {root} is a file, not a folder")
    for parent in [root, *root.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--out {root}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK):
                raise ValueError(f"--out {root}: {parent} is not writable")
            break
    if report.suffix != ".md":
        raise ValueError(f"--report {report} must be a Markdown file name ending in .md")
    if report.is_dir():
        raise ValueError(f"--report {report} is a folder; give the report's file name")
    for parent in report.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"--report {report}: {parent} is a file, not a folder")
            break
    marker = root / "reproduce.json"
    if marker.exists():
        try:
            was_quick = bool(json.loads(marker.read_text())["quick"])
        except (ValueError, KeyError, TypeError):
            raise ValueError(f"{marker} is damaged; remove it (the sweeps next to it are kept)") from None
        if was_quick != quick:
            kind = "a --quick reproduction" if was_quick else "a full reproduction"
            raise ValueError(
                f"--out {root} holds {kind}; a {'quick' if quick else 'full'} run would redraw its report and figures "
                "from another design: use another --out folder"
            )
    for name in SWEEPS:
        folder = root / name
        run_json, csv_path = folder / "run.json", folder / "results.csv"
        if run_json.exists():
            try:
                ok = isinstance(json.loads(run_json.read_text()), dict)
            except ValueError:
                ok = False
            if not ok:
                raise ValueError(f"{run_json} is damaged: remove {folder} to recompute that experiment (the others are kept)")
        elif csv_path.exists() and csv_path.stat().st_size:
            raise ValueError(f"{csv_path} has no run.json: remove {folder} to recompute that experiment (the others are kept)")


def _loadavg() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:  # pragma: no cover - not on every platform
        return None
