"""``swarm-env reproduce``: the paper's section 4 as a declarative list of sweeps and a generated report.

Every experiment is a :class:`Sweep` (a call of :func:`~swarm_env.evaluation.frequency_sweep` with
its own output folder) or a time series (:func:`~swarm_env.evaluation.timeseries`). The report
(:func:`write_report`) reads only the files the sweeps write (``results.csv``, ``run.json``) and the
time-series summary, and computes every number and every verdict from them with the criteria it
prints, so it can be regenerated, and checked, from those files alone.

    swarm-env reproduce --quick --out reproduction-quick   # 5 omegas, 2 trials: 75-110 s
    swarm-env reproduce --out reproduction                  # the full protocol (20 trials)

Sweeps resume like ``swarm-env sweep`` (keyed on their run.json); a quick run's rows are the full
run's rows for trials 0-1 at 5 of the 15 frequencies, bit for bit.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_env.evaluation.controllers import PAPER_GAMMAS, paper_controllers
from swarm_env.evaluation.results import SweepResult, controller_style
from swarm_env.evaluation.sweep import DEFAULT_OMEGAS, frequency_sweep, timeseries

__all__ = ["SWEEPS", "Sweep", "reproduce", "write_report"]

#: The quick run's frequencies: 5 of the 15 defaults, so its rows are a subset of the full run's.
QUICK_OMEGAS = tuple(DEFAULT_OMEGAS[i] for i in (0, 4, 7, 10, 14))
QUICK_TRIALS = 2
#: A ratio rho_Tf(gamma) / rho_Tf(none) at or above this counts as "the same response as no CBF".
SAME = 0.9
#: A run "keeps r_s" when its minimum distance is at least r_s minus this (the QP's round-off is ~1e-9 m).
KEEP_TOL = 1e-5
ALT_GAMMAS: tuple[float | None, ...] = (None, 0.5, 5.0)
STUDY_GAMMAS: tuple[float | None, ...] = (None, 0.5, 1.0, 5.0, 10.0, 20.0)
TC_GAMMAS: tuple[float | None, ...] = (None, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0)
OMEGA_T8 = round(2 * math.pi / 8.0, 6)


@dataclass(frozen=True)
class Sweep:
    """One frequency sweep of the report: ``frequency_sweep`` into ``OUT/folder``.

    ``overrides`` holds SwarmConfig overrides (what ``swarm-env sweep --set`` takes); ``omegas`` None
    means the 15 default frequencies. ``quick`` runs keep the first :data:`QUICK_TRIALS` trials and,
    for the default frequencies, :data:`QUICK_OMEGAS`.
    """

    folder: str
    case: int
    gammas: tuple[float | None, ...] = (None, *PAPER_GAMMAS)
    overrides: tuple[tuple[str, Any], ...] = ()
    omegas: tuple[float, ...] | None = None
    trials: int = 20
    window_offset: float = 0.0

    def design(self, quick: bool = False) -> tuple[list[float], int]:
        omegas = list(self.omegas) if self.omegas is not None else list(QUICK_OMEGAS if quick else DEFAULT_OMEGAS)
        return [float(w) for w in omegas], min(self.trials, QUICK_TRIALS) if quick else self.trials

    def controllers(self) -> dict[str, Any]:
        return paper_controllers(self.gammas)

    def run(
        self,
        root: Path | None,
        quick: bool = False,
        progress: bool = True,
        max_batch: int = 1024,
        omegas: Sequence[float] | None = None,
        trials: int | None = None,
        executor: Any = None,
    ) -> SweepResult:
        """Run (or resume) the sweep into ``root/folder``; ``omegas``/``trials`` run a slice of it."""
        design_omegas, design_trials = self.design(quick)
        return frequency_sweep(
            self.controllers(),
            case=self.case,
            omegas=design_omegas if omegas is None else list(omegas),
            trials=design_trials if trials is None else trials,
            out=None if root is None else root / self.folder,
            progress=progress,
            window_offset=self.window_offset,
            max_batch=max_batch,
            executor=executor,
            **dict(self.overrides),
        )

    def load(self, root: Path, quick: bool = False) -> SweepResult:
        """The rows of exactly this design from ``root/folder`` (a folder may hold more trials or omegas)."""
        folder = root / self.folder
        if not (folder / "results.csv").exists():
            raise FileNotFoundError(f"{folder / 'results.csv'} is missing: run swarm-env reproduce --out {root} first")
        res = SweepResult.read(folder)
        omegas, trials = self.design(quick)
        rows = res.rows
        keep = (
            rows["controller"].isin(list(self.controllers()))
            & np.isin(np.round(rows["omega"].to_numpy(float), 6), np.round(omegas, 6))
            & (rows["trial"] < trials)
        )
        return SweepResult(rows[keep], res.config)


def _alt(folder: str, **kw: Any) -> Sweep:
    """Case 1 with the controllers none, gamma = 0.5 and 5, 10 trials: the alternative readings."""
    return Sweep(folder, 1, gammas=ALT_GAMMAS, trials=10, **kw)


def _study(folder: str, **kw: Any) -> Sweep:
    """Case 1 with six controllers, 5 trials: the parameter studies."""
    return Sweep(folder, 1, gammas=STUDY_GAMMAS, trials=5, **kw)


def _all_sweeps() -> list[Sweep]:
    return [
        Sweep("case1", 1),
        Sweep("case2", 2),
        Sweep("case3", 3),
        Sweep("case1_T8", 1, omegas=(OMEGA_T8,)),
        Sweep("case2_eta5", 2, overrides=(("eta", 5.0),), trials=10),
        _study("study_m0.5", overrides=(("m", 0.5),)),
        _study("study_m1"),
        _study("study_m2", overrides=(("m", 2.0),)),
        _study("study_eta5", overrides=(("eta", 5.0),)),
        _study("study_eta10", overrides=(("eta", 10.0),)),
        _study("study_eta40", overrides=(("eta", 40.0),)),
        *(
            Sweep(f"study_Tc{tc:g}", 1, gammas=TC_GAMMAS, overrides=(("T_c", tc),), omegas=(OMEGA_T8,), trials=10)
            for tc in (0.01, 0.02, 0.04, 0.08)
        ),
        _alt("position_x8", overrides=(("layout_center", (8.0, 0.0)),)),
        _alt("alt_base"),
        # what rho_Tf measures when nothing drives the swarm (A must be > 0): leftover relaxation
        _alt("alt_unforced_A1e-9", overrides=(("normalize_gradient", False), ("A", 1e-9))),
        _alt("alt_unnormalised_A0.01", overrides=(("normalize_gradient", False),)),
        # A = lambda / (2 pi): max |grad c| = 1, so max |f_P| = k_P as in the normalised reading
        _alt("alt_unnormalised_A5.093", overrides=(("normalize_gradient", False), ("A", 32.0 / (2 * math.pi)))),
        _alt("alt_grid_4x5", overrides=(("layout_shape", (4, 5)),)),
        _alt("alt_hexagonal", overrides=(("layout", "hexagonal"),)),
        _alt("alt_window1", window_offset=1.0),
        _alt("alt_window2", window_offset=2.0),
    ]


#: Every sweep of the report, by folder name.
SWEEPS: dict[str, Sweep] = {s.folder: s for s in _all_sweeps()}
#: The time series of Figs. 3 and 4 (Case 1, trial 0), by forcing period.
TIMESERIES_PERIODS = (8.0, 0.5, 2.0)


# ------------------------------------------------------------------------------------ running
def run_timeseries(root: Path) -> pd.DataFrame:
    """Figs. 3-4's time series (Case 1, trial 0): full series to ``root/timeseries/`` (regenerable,
    kept out of git) and a per-controller summary to ``root/timeseries_summary.csv`` (what the report reads)."""
    (root / "timeseries").mkdir(parents=True, exist_ok=True)
    summary = []
    for period in TIMESERIES_PERIODS:
        df = timeseries(paper_controllers(), case=1, period=period, trial=0, seed=0)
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


# ------------------------------------------------------------------------------------ numbers
def _key(name: str) -> float:
    return -1.0 if name == "none" else float(name.split("=")[1])


def means(res: SweepResult, col: str = "rho_Tf") -> pd.DataFrame:
    """Mean over the connected trials: omega down, controllers across (no CBF first, then by gamma).

    A cell where fewer than half of the trials stayed connected is NaN ("torn"): the mean of the few
    survivors would compare another population of runs.
    """
    t = res.valid_rows.pivot_table(index="omega", columns="controller", values=col, aggfunc="mean").sort_index()
    share = res.connected_share.reindex(index=t.index, columns=t.columns)
    t = t.where(share >= 0.5)
    return t[sorted(t.columns, key=_key)]


def ratios(res: SweepResult, col: str = "rho_Tf") -> pd.DataFrame:
    """rho_Tf(gamma) / rho_Tf(none) per omega (trial means, connected runs; NaN where either is torn)."""
    m = means(res, col)
    return m.drop(columns="none").div(m["none"], axis=0)


def deviation(res: SweepResult) -> pd.Series:
    """Per controller, the typical factor between its response and no CBF's: exp(mean over omegas of
    |ln ratio|) (1 = the same curve; 0.5 and 2 count alike)."""
    r = ratios(res)
    return np.exp(np.abs(np.log(r)).mean())


def threshold(res: SweepResult, level: float = SAME) -> float | None:
    """The smallest gamma from which every larger gamma stays within a factor 1/``level`` of the no-CBF
    response (:func:`deviation`)."""
    dev = deviation(res)
    return _smallest_matching(dict(zip((_key(c) for c in dev.index), dev.to_numpy())), level)


def _smallest_matching(dev: dict[float, float], level: float) -> float | None:
    """From the largest gamma down, the last one before the first whose deviation exceeds 1/level."""
    out = None
    for gamma in sorted(dev, reverse=True):
        if not dev[gamma] <= 1.0 / level:
            break
        out = gamma
    return out


def threshold_spread(res: SweepResult, draws: int = 200, seed: int = 0, level: float = SAME) -> dict[str, float]:
    """How stable :func:`threshold` is: its value over ``draws`` bootstrap resamples of the trials
    (trial k is the same start for every controller and omega, so trials are resampled jointly),
    as {threshold: share of the resamples}; "none" where no gamma qualifies. Deterministic (``seed``)."""
    rows = res.rows
    omegas = np.sort(rows["omega"].unique())
    names = sorted(rows["controller"].unique(), key=_key)
    trials = np.sort(rows["trial"].unique())
    V = np.full((len(omegas), len(names), len(trials)), np.nan)
    wi = np.searchsorted(omegas, rows["omega"].to_numpy())
    ci = np.array([names.index(c) for c in rows["controller"]])
    ti = np.searchsorted(trials, rows["trial"].to_numpy())
    V[wi, ci, ti] = np.where(res.fragmented.to_numpy(), np.nan, rows["rho_Tf"].to_numpy(dtype=float))
    present = np.zeros(V.shape, dtype=bool)
    present[wi, ci, ti] = True
    gammas = [_key(c) for c in names[1:]]
    rng = np.random.default_rng(seed)
    counts: dict[str, int] = {}
    for _ in range(draws):
        pick = rng.integers(0, len(trials), len(trials))
        v, p = V[..., pick], present[..., pick]
        ok = np.isfinite(v)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.where(ok, v, 0.0).sum(-1) / ok.sum(-1)
            m[ok.sum(-1) < 0.5 * p.sum(-1)] = np.nan  # the torn-cell rule of means()
            dev = np.exp(np.nanmean(np.abs(np.log(m[:, 1:] / m[:, :1])), axis=0))
        th = _smallest_matching(dict(zip(gammas, dev)), level)
        key = "none" if th is None else f"{th:g}"
        counts[key] = counts.get(key, 0) + 1
    return {k: v / draws for k, v in sorted(counts.items(), key=lambda kv: -kv[1])}


def _spread_text(spread: dict[str, float]) -> str:
    return ", ".join(f"{k} in {100 * v:.0f} %" for k, v in spread.items())


def shape(res: SweepResult, col: str = "rho_Tf") -> dict[str, Any]:
    """The no-CBF curve (where connected): argmax omega, how many of its steps fall, its interior local maxima."""
    y = means(res, col)["none"].dropna()
    w, v = y.index.to_numpy(), y.to_numpy()
    interior = [float(w[i]) for i in range(1, len(v) - 1) if v[i] > v[i - 1] and v[i] > v[i + 1]]
    return {"argmax": float(w[int(np.argmax(v))]), "falls": int(np.sum(np.diff(v) < 0)), "steps": len(v) - 1, "peaks": interior}


def crossing(res: SweepResult, level: float = 0.1) -> float:
    """The highest omega at which the no-CBF rho_Tf falls through ``level`` (log-log interpolated).

    It stands in for the paper's "peak frequency" when there is no peak: a response that moves to
    higher frequencies (as the paper says a smaller m or eta does) crosses any fixed level later.
    """
    y = means(res)["none"].dropna()
    w, v = np.log(y.index.to_numpy()), np.log(y.to_numpy())
    lv = math.log(level)
    for i in range(len(v) - 2, -1, -1):
        if v[i] >= lv > v[i + 1]:
            return float(math.exp(w[i] + (v[i] - lv) / (v[i] - v[i + 1]) * (w[i + 1] - w[i])))
    return float("nan")


def kept(res: SweepResult, r_s: float) -> pd.DataFrame:
    """Per controller: worst minimum distance and trials below r_s - KEEP_TOL (over every row)."""
    rows = res.rows
    g = rows.groupby("controller")["min_distance"]
    below = (rows["min_distance"] < r_s - KEEP_TOL).groupby(rows["controller"]).sum().astype(int)
    out = pd.DataFrame({"worst": g.min(), "below": below, "runs": g.size().astype(int)})
    return out.loc[sorted(out.index, key=_key)]


def _th(th: float | None) -> str:
    return "none of the gammas (even the largest deviates)" if th is None else f"{th:g}"


def _f(v: float, digits: int = 4) -> str:
    if not np.isfinite(v):
        return "-"
    return f"{v:.2e}" if 0 < abs(v) < 10 ** (-digits + 1) else f"{v:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(map(str, r)) + " |" for r in rows)]


def mean_std_table(res: SweepResult, col: str = "rho_Tf") -> list[str]:
    """omega down, controllers across: 'mean ± std' over the connected trials, or 'torn (k/n)' where
    k of the n trials fragmented and fewer than half stayed connected."""
    g = res.valid_rows.groupby(["omega", "controller"])[col].agg(["mean", "std"])
    n_all = res.rows.groupby(["omega", "controller"]).size()
    n_torn = res.fragmented.groupby([res.rows["omega"], res.rows["controller"]]).sum()
    names = sorted(res.rows["controller"].unique(), key=_key)
    rows = []
    for w in sorted(res.rows["omega"].unique()):
        cells = []
        for c in names:
            n, torn = int(n_all[(w, c)]), int(n_torn[(w, c)])
            if torn > n / 2:
                cells.append(f"torn ({torn}/{n})")
            elif n - torn == 1:
                cells.append(f"{_f(g.loc[(w, c), 'mean'])} (1 trial)")
            else:
                cells.append(f"{_f(g.loc[(w, c), 'mean'])} ± {_f(g.loc[(w, c), 'std'])}")
        rows.append([f"{w:.3f}", *cells])
    return _table(["omega (rad/s)", *names], rows)


def ratio_table(res: SweepResult) -> list[str]:
    r, dev = ratios(res), deviation(res)
    return _table(
        ["controller", "deviation factor", "mean ratio over omegas", "min", "max", "omega of min"],
        [[c, _f(dev[c], 3), _f(r[c].mean()), _f(r[c].min()), _f(r[c].max()), f"{r[c].idxmin():.3f}"] for c in r.columns],
    )


def _frag_note(res: SweepResult) -> list[str]:
    if not res.n_fragmented:
        return ["All runs stayed connected (no fragmented rows)."]
    by = res.rows[~res.rows.index.isin(res.valid_rows.index)].groupby("omega").size()
    where = ", ".join(f"{w:.3f} ({n})" for w, n in by.items())
    return [
        f"**{res.n_fragmented} of {len(res.rows)} runs fragmented** (torn: some robots never came within r_v of the "
        f"rest during the measurement window) and are left out of every mean and ratio; by omega (rad/s): {where}."
    ]


# ------------------------------------------------------------------------------------ figures
def _plot_curves(curves: list[tuple[str, SweepResult, str]], path: Path, title: str, quantity: str = "rho_Tf") -> None:
    """One panel: the no-CBF curve of several sweeps (label, result, colour)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, res, color in curves:
        y = means(res, quantity)["none"].dropna()
        ax.loglog(y.index, y.to_numpy(), marker="o", markersize=3, color=color, label=label)
    ax.set(xlabel="omega = 2 pi / T_f (rad/s)", ylabel=f"{quantity}, no CBF (mean)", title=title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_timeseries(root: Path, figs: Path) -> None:
    import matplotlib.pyplot as plt

    if not all((root / "timeseries" / f"case1_T{p:g}.csv").exists() for p in TIMESERIES_PERIODS):
        return  # the raw series are regenerable and not kept in git: keep the figures that are there
    data = {p: pd.read_csv(root / "timeseries" / f"case1_T{p:g}.csv") for p in TIMESERIES_PERIODS}
    names = sorted(data[8.0]["controller"].unique(), key=_key)
    style = {n: controller_style(n, None if n == "none" else _key(n)) for n in names}
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax in axes:
        for n in names:
            g = data[8.0][data[8.0]["controller"] == n]
            ax.plot(g["t"], g["min_distance"], label=n, **style[n])
        ax.axhline(0.8, color="green", linewidth=1.5, label="r_s = 0.8")
        ax.set(xlabel="t (s)", ylabel="minimum inter-robot distance (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title("Case 1, T_f = 8 s, trial 0 (cf. paper Fig. 3)")
    axes[1].set(ylim=(0.78, 0.83), title="zoom around r_s")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(figs / "fig3_min_distance_T8.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, p in zip(axes, (0.5, 2.0)):
        for n in names:
            g = data[p][data[p]["controller"] == n]
            ax.plot(g["t"], g["rho"], label=n, **style[n])
        ax.set(xlabel="t (s)", ylabel="rho = l_y / l_x", title=f"Case 1, T_f = {p:g} s, trial 0 (cf. paper Fig. 4)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(figs / "fig4_rho_T0.5_T2.png", dpi=110)
    plt.close(fig)


def _plot_extent(results: dict[str, SweepResult], path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (label, res), color in zip(results.items(), ("tab:blue", "tab:orange", "tab:red")):
        rows = res.rows[res.rows["controller"] == "none"]
        y = rows.groupby("omega")["max_extent"].median()
        ax.loglog(y.index, y.to_numpy(), marker="o", markersize=3, color=color, label=label)
    ax.set(xlabel="omega (rad/s)", ylabel="max extent over the run, no CBF (median, m)", title="tearing at low frequency")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------ report
@dataclass
class _Report:
    root: Path
    path: Path
    quick: bool
    figures: bool
    lines: list[str] = field(default_factory=list)
    verdicts: list[list[str]] = field(default_factory=list)
    cache: dict[str, SweepResult] = field(default_factory=dict)

    def get(self, name: str) -> SweepResult:
        if name not in self.cache:
            self.cache[name] = SWEEPS[name].load(self.root, self.quick)
        return self.cache[name]

    def link(self, target: Path) -> str:
        return Path(os.path.relpath(target, self.path.parent)).as_posix()

    def figure(self, name: str, caption: str, draw: Callable[[Path], None]) -> None:
        target = self.root / "figures" / name
        if self.figures:
            target.parent.mkdir(parents=True, exist_ok=True)
            draw(target)
        self.lines += [f"![{name}]({self.link(target)})", "", f"*{caption}*", ""]

    def data(self, *names: str) -> str:
        return ", ".join(f"[{n}]({self.link(self.root / n / 'results.csv')})" for n in names)

    def verdict(self, claim: str, measured: str, criterion: str, ok: bool | str | None) -> None:
        """``ok``: True / False, None for "partly", or a string shown as it is (e.g. "reported")."""
        label = ok if isinstance(ok, str) else {True: "**yes**", False: "**no**", None: "**partly**"}[ok]
        self.verdicts.append([claim, measured, criterion, label])


def _case_section(rep: _Report, name: str, title: str, r_s: float) -> SweepResult:
    res = rep.get(name)
    omegas, trials = SWEEPS[name].design(rep.quick)
    rep.lines += [f"## {title}", "", f"Data: {rep.data(name)} ({len(omegas)} omegas x {trials} trials per controller).", ""]
    rep.figure(
        f"{name}_frequency_response.png",
        f"{title}: rho_Tf (band: 16th-84th percentile over trials), lock-in gain, worst minimum distance",
        lambda p: res.plot(p, title=title),
    )
    sh = shape(res)
    rep.lines += [
        f"rho_Tf (eq. 20), mean ± sample std over the connected trials ({len(omegas)} omegas):",
        "",
        *mean_std_table(res),
        "",
        *_frag_note(res),
        "",
        f"- No-CBF curve: largest at {sh['argmax']:.3f} rad/s; {sh['falls']} of its {sh['steps']} steps fall; "
        + (
            f"interior local maxima at {', '.join(f'{w:.3f}' for w in sh['peaks'])} rad/s."
            if sh["peaks"]
            else "no interior maximum."
        ),
        "",
        "Ratio of trial means rho_Tf(gamma) / rho_Tf(none), over the omegas where neither is torn:",
        "",
        *ratio_table(res),
        "",
        f"Deviation factor: exp(mean over omegas of |ln ratio|), 1 for the same curve. Smallest gamma from which "
        f"every larger gamma deviates by at most a factor {1 / SAME:.3g}: **{_th(threshold(res))}**. Over 200 bootstrap "
        f"resamples of the trials it is {_spread_text(threshold_spread(res))} of them.",
        "",
        f"Minimum distance over each run (r_s = {r_s}; 'below' counts runs under r_s - {KEEP_TOL:g} m):",
        "",
        *_table(
            ["controller", "worst (m)", "runs below", "runs"],
            [[c, f"{k.worst:.6f}", int(k.below), int(k.runs)] for c, k in kept(res, r_s).iterrows()],
        ),
        "",
    ]
    return res


def _verdict_peak(rep: _Report, res: SweepResult, where: tuple[float, float], claim: str, case: str) -> None:
    sh = shape(res)
    peaks = [w for w in sh["peaks"] if where[0] <= w <= where[1]]
    rep.verdict(
        claim,
        f"{case}: largest at {sh['argmax']:.3f} rad/s, {sh['falls']} of {sh['steps']} steps fall"
        + (f", interior maxima at {', '.join(f'{w:.3f}' for w in sh['peaks'])}" if sh["peaks"] else ", no interior maximum"),
        f"an interior local maximum of the mean no-CBF rho_Tf in [{where[0]:g}, {where[1]:g}] rad/s",
        bool(peaks),
    )


def _study_section(rep: _Report, title: str, param: str, variants: list[tuple[float, str]], claim: str) -> None:
    """m or eta study: bandwidth and threshold gamma per value of the parameter."""
    res = {v: rep.get(n) for v, n in variants}
    rep.lines += [f"## {title}", "", f"Data: {rep.data(*(n for _, n in variants))}.", ""]
    colors = ("tab:blue", "tab:green", "tab:orange", "tab:red", "tab:purple")
    rep.figure(
        f"study_{param}.png",
        f"No-CBF rho_Tf against omega for each {param} (Case 1 otherwise)",
        lambda p: _plot_curves([(f"{param} = {v:g}", r, c) for (v, r), c in zip(res.items(), colors)], p, title),
    )
    rows, crossings, thresholds = [], [], []
    for v, r in res.items():
        sh, c, th = shape(r), crossing(r), threshold(r)
        crossings.append(c)
        thresholds.append(math.inf if th is None else th)
        peak = ", ".join(f"{w:.3f}" for w in sh["peaks"]) or "none"
        rows.append([f"{v:g}", f"{sh['argmax']:.3f}", peak, _f(c, 3), "-" if th is None else f"{th:g}"])
        rows[-1].append(_f(deviation(r).get("gamma=1", np.nan), 3))
    rep.lines += [
        *_table(
            [
                param,
                "argmax omega (none)",
                "interior maxima",
                "omega where rho_Tf = 0.1 (rad/s)",
                "threshold gamma",
                "deviation factor gamma=1",
            ],
            rows,
        ),
        "",
        "None of these curves has the paper's peak. The frequency at which the no-CBF rho_Tf falls through 0.1 "
        "stands in for it: a response that moves to higher frequencies crosses a fixed level later. The threshold "
        f"gamma is the smallest from which every larger gamma stays within a factor {1 / SAME:.3g} of no CBF.",
        "",
    ]
    # values are listed from small to large: the claim is that both fall as the parameter grows
    falls = all(a > b for a, b in itertools.pairwise(crossings))
    th_ok = all(a >= b for a, b in itertools.pairwise(thresholds)) and thresholds[0] > thresholds[-1]
    rep.verdict(
        claim,
        f"rho_Tf = 0.1 at {' / '.join(_f(c, 3) for c in crossings)} rad/s and threshold gamma "
        f"{' / '.join('none' if t == math.inf else f'{t:g}' for t in thresholds)} "
        f"for {param} = {' / '.join(f'{v:g}' for v in res)}",
        f"the crossing frequency falls strictly as {param} grows (the response moves up as {param} shrinks), and the "
        "threshold gamma falls too (not rising, lower at the largest value)",
        True if falls and th_ok else (None if falls or th_ok else False),
    )


def write_report(
    root: str | Path, path: str | Path | None = None, quick: bool = False, figures: bool = True, write: bool = True
) -> str:
    """Write the Markdown report (default ``root/report.md``) from the files in ``root``; returns its text.

    ``figures=False`` leaves the PNGs alone and ``write=False`` only returns the text: the text is a
    function of the CSVs alone, which is how a test checks a committed report against its data.
    """
    root = Path(root)
    path = Path(path) if path is not None else root / "report.md"
    rep = _Report(root, path, quick, figures)
    from swarm_env.config import SwarmConfig

    r_s = SwarmConfig().r_s
    body = rep.lines
    c1 = _case_section(rep, "case1", "Case 1: 20 robots, 5 x 4 grid, eta = 20 (paper Figs. 3-5)", r_s)
    c2 = _case_section(rep, "case2", "Case 2: 36 robots, 9 x 4 grid, eta = 20 (the case list; paper Fig. 6)", r_s)
    c3 = _case_section(rep, "case3", "Case 3: 20 robots, 5 x 4 grid, eta = 5 (paper Fig. 7)", r_s)
    c2e = _case_section(rep, "case2_eta5", "Case 2 with eta = 5 (the caption of Fig. 6)", r_s)
    _verdict_peak(rep, c1, (0.5, 2.0), "The no-CBF response peaks near 1 rad/s at eta = 20 (Figs. 5-6)", "Case 1")
    _verdict_peak(rep, c2, (0.5, 2.0), "... and in Case 2 (Fig. 6, eta = 20)", "Case 2")
    _verdict_peak(rep, c2e, (1.0, 4.0), "... or, with the caption's eta = 5, near 2 rad/s (Fig. 6)", "Case 2, eta = 5")
    _verdict_peak(rep, c3, (1.0, 4.0), "The no-CBF response peaks near 2 rad/s at eta = 5 (Fig. 7)", "Case 3")
    for res, case in ((c1, "Case 1"), (c2, "Case 2")):
        th, dev = threshold(res), deviation(res)
        small = [c for c in dev.index if _key(c) < 1]
        rep.verdict(
            f"gamma < 1 deviates from no CBF and gamma >= 1 does not ({case})",
            f"deviation factors {', '.join(f'{c}: {dev[c]:.2f}' for c in dev.index)}; threshold gamma {_th(th)} "
            f"(bootstrap: {_spread_text(threshold_spread(res))})",
            f"every gamma < 1 deviates by more than a factor {1 / SAME:.3g} and the threshold gamma is <= 1 "
            "(partly: only the first holds)",
            True
            if th is not None and th <= 1 and all(dev[c] > 1 / SAME for c in small)
            else (None if all(dev[c] > 1 / SAME for c in small) else False),
        )
    th1, th3 = threshold(c1), threshold(c3)
    rep.verdict(
        "With eta = 5 the threshold moves up: gamma < 2 deviates, larger gammas do not (Case 3)",
        f"threshold gamma {_th(th1)} (Case 1) -> {_th(th3)} (Case 3)",
        "yes: Case 3's threshold is larger than Case 1's; partly: it moves up but no gamma of the grid matches no CBF",
        (None if th3 is None else th3 > th1) if th1 is not None else False,
    )
    # eq. (18): a low-pass with breakpoint gamma leaves omega < gamma unaffected and cuts omega > gamma
    r1 = ratios(c1)
    parts, ok = [], []
    for gamma in (0.5, 1.0):
        col = r1[f"gamma={gamma:g}"].dropna()
        below, above = col[col.index < gamma].mean(), col[col.index > gamma].mean()
        parts.append(f"gamma = {gamma:g}: {_f(below, 2)} below omega = gamma, {_f(above, 2)} above")
        if np.isfinite(below) and np.isfinite(above):
            ok.append(bool(below >= SAME and above < below))
    rep.verdict(
        "The CBF acts as a low-pass with breakpoint gamma, eq. (18) (Case 1)",
        "mean ratio " + "; ".join(parts),
        f"ratio >= {SAME} below omega = gamma and lower above it (where both are measured)",
        None if not ok else (all(ok) if all(ok) or not any(ok) else None),
    )

    # ---- Fig. 3: minimum distance at T_f = 8 s
    t8 = rep.get("case1_T8")
    k8 = kept(t8, r_s)
    body += [
        "## Minimum distance at T_f = 8 s (paper Fig. 3)",
        "",
        f"Data: {rep.data('case1_T8')}, and trial 0's time series ([summary]({rep.link(root / 'timeseries_summary.csv')})).",
        "",
    ]
    if figures:
        (root / "figures").mkdir(parents=True, exist_ok=True)
        _plot_timeseries(root, root / "figures")
    body += [f"![Fig. 3]({rep.link(root / 'figures' / 'fig3_min_distance_T8.png')})", ""]
    g = t8.rows.groupby("controller")["min_distance"]
    body += [
        *_table(
            ["controller", "mean", "std", "min over trials", "max over trials", f"runs below r_s - {KEEP_TOL:g}"],
            [
                [
                    c,
                    f"{g.mean()[c]:.6f}",
                    f"{np.nan_to_num(g.std()[c]):.6f}",
                    f"{g.min()[c]:.6f}",
                    f"{g.max()[c]:.6f}",
                    f"{k8.below[c]} / {k8.runs[c]}",
                ]
                for c in k8.index
            ],
        ),
        "",
    ]
    none_below = k8.below["none"] == k8.runs["none"]
    rep.verdict(
        "Without CBF the minimum distance falls below r_s = 0.8 at T_f = 8 s (Fig. 3)",
        f"mean {g.mean()['none']:.4f}; below r_s in {k8.below['none']} of {k8.runs['none']} runs",
        "every no-CBF run goes below r_s",
        bool(none_below),
    )
    safe = [c for c in k8.index if c != "none" and _key(c) <= 20]
    bad = [c for c in safe if k8.below[c]]
    rep.verdict(
        "With CBF the distance stays >= r_s; gamma = 100 grazes it (Fig. 3)",
        f"gamma <= 20: {sum(k8.below[c] for c in safe)} runs below r_s - {KEEP_TOL:g}; gamma = 100: "
        f"{k8.below.get('gamma=100', 0)} of {k8.runs.get('gamma=100', 0)} below, worst {k8.worst.get('gamma=100', np.nan):.6f}",
        f"no run with gamma <= 20 below r_s - {KEEP_TOL:g} m, and gamma = 100 below it",
        not bad and k8.below.get("gamma=100", 0) > 0,
    )

    below = {}
    for name, label in (("case1", "Case 1"), ("case2", "Case 2"), ("case3", "Case 3"), ("case2_eta5", "Case 2, eta = 5")):
        k = kept(rep.get(name), r_s)
        bad_g = [c for c in k.index if c != "none" and k.below[c]]
        below[label] = ", ".join(f"{c} ({k.below[c]}/{k.runs[c]}, worst {k.worst[c]:.4f})" for c in bad_g) or "none"
    rep.verdict(
        "The CBF keeps r_s in every case, over the whole frequency sweep",
        "; ".join(f"{label}: {text}" for label, text in below.items()) + f" (gammas with runs below r_s - {KEEP_TOL:g} m)",
        f"no run with a CBF below r_s - {KEEP_TOL:g} m, in any case and at any frequency",
        all(text == "none" for text in below.values()),
    )

    # ---- Fig. 4: aspect ratio
    ts = pd.read_csv(root / "timeseries_summary.csv")
    body += ["## Aspect ratio under small gamma (paper Fig. 4)", ""]
    body += [f"![Fig. 4]({rep.link(root / 'figures' / 'fig4_rho_T0.5_T2.png')})", ""]
    body += [
        *_table(
            ["T_f (s)", "controller", "rho(0)", "mean rho, last 10 s", "min", "max", "min distance (m)"],
            [
                [
                    f"{r.period:g}",
                    r.controller,
                    f"{r.rho0:.4f}",
                    f"{r.rho_mean_last10s:.4f}",
                    f"{r.rho_min_last10s:.4f}",
                    f"{r.rho_max_last10s:.4f}",
                    f"{r.min_distance:.6f}",
                ]
                for r in ts[ts["period"] != 8.0].itertuples()
            ],
        ),
        "",
        "Trial 0 only, as in the paper's figure.",
        "",
    ]
    t05 = ts[ts["period"] == 0.5].set_index("controller")["rho_mean_last10s"]
    drift = (t05 - t05["none"]).abs()
    small = [c for c in drift.index if c != "none" and _key(c) < 1]
    large = [c for c in drift.index if c != "none" and _key(c) >= 1]
    rep.verdict(
        "gamma < 1 does not keep the initial aspect ratio; gamma >= 1 does (Fig. 4, T_f = 0.5 s)",
        f"|mean rho - no-CBF mean rho| over the last 10 s: {', '.join(f'{c}: {drift[c]:.3f}' for c in small + large)}",
        "every gamma < 1 differs from no CBF by > 0.05 and every gamma >= 1 by < 0.01",
        True
        if all(drift[c] > 0.05 for c in small) and all(drift[c] < 0.01 for c in large)
        else (None if all(drift[c] > 0.05 for c in small) else False),
    )

    # ---- studies: m, eta, T_c, position
    _study_section(
        rep,
        "Study: the mass m (Case 1, eta = 20)",
        "m",
        [(0.5, "study_m0.5"), (1.0, "study_m1"), (2.0, "study_m2")],
        "A smaller m raises the peak frequency and needs a larger lower limit of gamma (section 4)",
    )
    _study_section(
        rep,
        "Study: the viscosity eta (Case 1, m = 1)",
        "eta",
        [(5.0, "study_eta5"), (10.0, "study_eta10"), (20.0, "study_m1"), (40.0, "study_eta40")],
        "A smaller eta raises the peak frequency and needs a larger lower limit of gamma (section 4)",
    )
    tcs = [0.01, 0.02, 0.04, 0.08]
    body += ["## Study: the control period T_c (Case 1, omega = 2 pi / 8)", ""]
    body += [f"Data: {rep.data(*(f'study_Tc{tc:g}' for tc in tcs))}.", ""]
    rows, limits = [], []
    for tc in tcs:
        k = kept(rep.get(f"study_Tc{tc:g}"), r_s)
        cbf = [c for c in k.index if c != "none"]
        limit = None
        for c in cbf:  # the largest gamma below which every gamma keeps r_s
            if k.below[c]:
                break
            limit = _key(c)
        limits.append(limit)
        rows.append(
            [
                f"{tc:g}",
                f"{1 / tc:g}",
                "-" if limit is None else f"{limit:g}",
                ", ".join(f"{_key(c):g}" for c in cbf if not k.below[c]) or "none",
                *(f"{k.below[c]}/{k.runs[c]} ({k.worst[c]:.6f})" for c in cbf),
            ]
        )
    cbf_names = [c for c in kept(rep.get("study_Tc0.02"), r_s).index if c != "none"]
    body += [
        *_table(
            [
                "T_c (s)",
                "1/T_c",
                "largest gamma keeping r_s",
                "every gamma keeping r_s",
                *(f"{c}: below/runs (worst)" for c in cbf_names),
            ],
            rows,
        ),
        "",
        f"'Keeping r_s' means no run below r_s - {KEEP_TOL:g} m; the largest gamma keeping r_s is the largest below "
        "which every gamma of the grid does (at a large T_c the set of safe gammas need not be an interval). "
        "For comparison, 1/T_c is the limit a discrete-time argument gives "
        "(the margin may shrink by the factor 1 - gamma T_c per control period).",
        "",
    ]
    lims = [0.0 if x is None else x for x in limits]  # None: even the smallest gamma lets a run through
    rep.verdict(
        "A larger T_c lowers the upper limit of gamma (section 4)",
        f"largest gamma keeping r_s: {' / '.join('< ' + f'{_key(cbf_names[0]):g}' if x is None else f'{x:g}' for x in limits)} "
        f"for T_c = {' / '.join(f'{t:g}' for t in tcs)} s",
        "the limit does not rise with T_c and is lower at T_c = 0.08 than at 0.01",
        all(a >= b for a, b in itertools.pairwise(lims)) and lims[-1] < lims[0],
    )
    base, x8 = rep.get("alt_base"), rep.get("position_x8")
    body += ["## The swarm's position relative to the field", ""]
    body += [
        f"Data: {rep.data('alt_base', 'position_x8')}. The paper does not say where the swarm starts. Centred at x = 0 it "
        "straddles the point where the gradient of eq. (19) changes sign, so f_P squeezes and stretches it; centred at "
        "x = 8 m (a quarter wavelength) the gradient has the same sign on every robot, so f_P moves the swarm rather "
        "than deforming it.",
        "",
    ]
    rep.figure(
        "position_x8.png",
        "No-CBF rho_Tf, swarm centred at x = 0 and at x = 8 m",
        lambda p: _plot_curves([("x = 0", base, "black"), ("x = 8", x8, "tab:red")], p, "swarm position"),
    )
    m0, m8 = means(base)["none"], means(x8)["none"]
    ratio = (m8 / m0).dropna()
    body += [
        *_table(
            ["omega (rad/s)", "x = 0", "x = 8", "ratio"], [[f"{w:.3f}", _f(m0[w]), _f(m8[w]), _f(ratio[w])] for w in ratio.index]
        ),
        "",
    ]
    rep.verdict(
        "(unstated) Where the swarm starts: centred at x = 0",
        f"centring at x = 8 m scales the no-CBF rho_Tf by {_f(ratio.min(), 2)} to {_f(ratio.max(), 2)}",
        "not a claim of the paper: a key choice it leaves unstated",
        "reported",
    )

    # ---- tearing
    body += ["## Tearing at low frequency", ""]
    rep.figure(
        "tearing_max_extent.png",
        "Largest extent over the run without CBF (median over trials)",
        lambda p: _plot_extent({"Case 1": c1, "Case 2": c2, "Case 3": c3}, p),
    )
    ext = {k: r.rows[r.rows["controller"] == "none"].groupby("omega") for k, r in (("1", c1), ("2", c2), ("3", c3))}
    rows = []
    for w in sorted(c1.rows["omega"].unique()):
        cells = []
        for k in ext:
            g = ext[k].get_group(w)
            cells.append(f"{g['max_extent'].median():.2f} ({int(SweepResult(g).fragmented.sum())}/{len(g)})")
        rows.append([f"{w:.3f}", *cells])
    body += [
        "Median largest extent (m) of the no-CBF swarm, with (fragmented runs / runs):",
        "",
        *_table(["omega (rad/s)", "Case 1", "Case 2", "Case 3"], rows),
        "",
        "With the normalised gradient of eq. (5), f_P has magnitude k_P on every robot and opposite signs on the two "
        "sides of x = 0, flipping every half period: a detached half drifts at about k_P / eta, so the longer the "
        "half period, the further the halves separate (model reasoning, not a measurement).",
        "",
    ]

    # ---- alternative readings
    alts = [
        ("paper's literal reading", "alt_base"),
        ("unforced (A = 1e-9, un-normalised)", "alt_unforced_A1e-9"),
        ("un-normalised gradient, A = 0.01", "alt_unnormalised_A0.01"),
        ("un-normalised gradient, A = lambda / 2 pi", "alt_unnormalised_A5.093"),
        ("4 x 5 grid", "alt_grid_4x5"),
        ("hexagonal layout", "alt_hexagonal"),
        ("window 1 period earlier", "alt_window1"),
        ("window 2 periods earlier", "alt_window2"),
    ]
    body += ["## Alternative readings of the model (Case 1)", "", f"Data: {rep.data(*(n for _, n in alts))}.", ""]
    rows, any_peak = [], False
    for label, n in alts:
        r = rep.get(n)
        sh, m, q = shape(r), means(r)["none"], ratios(r).mean()
        near = [w for w in sh["peaks"] if 0.5 <= w <= 2.0]
        unforced = means(rep.get("alt_unforced_A1e-9"))["none"]
        forced = bool(np.all(m.to_numpy() > 10 * unforced.reindex(m.index).to_numpy()))
        any_peak |= bool(near) and forced and n != "alt_unforced_A1e-9"
        peaks = ", ".join(f"{w:.3f}" for w in sh["peaks"]) or "none"
        rows.append([label, _f(m.iloc[0]), _f(m.iloc[-1]), f"{sh['argmax']:.3f}", peaks, "yes" if forced else "no"])
        rows[-1] += [_f(q.get("gamma=0.5", np.nan)), _f(q.get("gamma=5", np.nan))]
    body += [
        *_table(
            [
                "reading",
                "none at the lowest connected omega",
                "none at 10 rad/s",
                "argmax",
                "interior maxima",
                "> 10x unforced everywhere",
                "ratio gamma=0.5",
                "ratio gamma=5",
            ],
            rows,
        ),
        "",
        "A maximum only counts as a forced response where the curve is more than 10x the unforced control at every "
        "frequency; otherwise it measures the relaxation of the initial perturbation.",
        "",
    ]
    rep.verdict(
        "An alternative reading of the model brings the peak near 1 rad/s back",
        f"{len(alts) - 1} readings tried (table in the section on alternative readings)",
        "an interior maximum in [0.5, 2] rad/s of a curve > 10x the unforced control",
        any_peak,
    )

    body += [
        "## Reading the results (model reasoning, not measurements)",
        "",
        "- **Why there is no resonance in the literal model.** With eq. (5)'s normalised gradient, f_P is k_P times the "
        "sign of the gradient: a square wave of fixed amplitude whatever the frequency. The swarm's x-extent moves at "
        "a force-limited speed of about k_P / eta, so the longer the half period, the further it goes, up to tearing; "
        "nothing in that produces a peak. The un-normalised reading makes the forcing smooth and linear, and the "
        "response is then a plain low-pass (or, at Table 1's A, too weak to measure above the initial relaxation).",
        "- **How the CBF changes the response.** Eq. (12) caps how fast two robots may approach, at about gamma times "
        "the remaining margin d - r_s, and leaves separation free. A small gamma slows the squeeze half of each cycle "
        "and not the stretch half, so the swarm ratchets longer along x and rho settles below its start (Fig. 4); the "
        "deformation ratio then drops at every frequency rather than above omega = gamma as eq. (18) suggests. At "
        "eta = 5 the free squeeze speed is four times higher, so a given gamma binds more: the threshold moves up.",
        "- **The upper limit of gamma.** Applied once per control period, eq. (12) lets the margin shrink by about the "
        "factor (1 - gamma T_c) per period, and the velocity term of h looks only T_c ahead: both get worse as "
        "gamma T_c grows, which is why a larger T_c lowers the largest safe gamma. The T_c table shows where the "
        "limit actually lies, which is below 1/T_c.",
        "- **gamma = 100 is chaotic** in these runs: a 1e-12 m change of the start changes its rho_Tf by up to ~0.2 "
        "(measured once and checked by the package's tests, not by this report), so compare such runs statistically.",
        "",
    ]

    # ---- the model-based recommendation
    from swarm_env.analysis import recommend_gamma

    bound_rows: list[list[Any]] = []
    for case_id, res in ((1, c1), (2, c2), (3, c3)):
        rec = recommend_gamma(SwarmConfig.paper_case(case_id))
        th = threshold(res)
        bound_rows.append(
            [case_id, f"{rec.damping_ratio:.2f}", f"{rec.lower:.3g}", _th(th), "-" if th is None else f"{th / rec.lower:.1f}x"]
        )
    body += [
        "## The model-based gamma bound (`swarm_env.analysis.recommend_gamma`) against the measured threshold",
        "",
        *_table(
            ["case", "damping ratio", "recommended lower bound (rad/s)", "measured threshold gamma", "measured / bound"],
            bound_rows,
        ),
        "",
        "The bound is the corner of the linearised x-deformation mode: a necessary condition, not a prediction of the "
        "threshold under the literal square-wave forcing.",
        "",
    ]

    # ---- header, verdicts, timings
    timings_path = root / "timings.json"
    timings = json.loads(timings_path.read_text()) if timings_path.exists() else {}
    used = {n: t for n, t in sorted(timings.items()) if n in SWEEPS or n == "timeseries"}
    total = sum(t["wall_time_s"] for t in used.values())
    commit = c1.config.get("git_commit")
    head = [
        "# Reproduction of section 4 of the paper (Cases 1-3, Figs. 3-7)",
        "",
        f"*Generated by `swarm-env reproduce{' --quick' if quick else ''}` from the files next to this report: "
        "every number and verdict below is computed from the sweeps' results.csv with the criterion shown.*",
        "",
        *(
            [
                "> **Quick run**: 5 frequencies and at most 2 trials per point. The verdicts below are computed the same "
                "way as for the full run but from far fewer trials, and can differ from it; use them as a smoke test.",
                "",
            ]
            if quick
            else []
        ),
        "**Protocol.** Table 1's parameters, eq. (5) as written (f_P = k_P grad c / ||grad c||), the decentralised "
        "QP (15) on eq. (12) with an actuator box of 200 N, T_c = 0.02 s. Each run lasts max(3 T_f, 30 s); rho_Tf "
        "(eq. 20) is max - min of rho = l_y / l_x over the run's last full forcing period, the gain is rho's first "
        "harmonic at the forcing frequency. Trial k starts from the same ±0.1 m perturbation of the grid for every "
        "controller and frequency (seed 0). A run is *fragmented* when the swarm is torn: the union of its r_v "
        "neighbour graphs at 20 instants of the measurement window has more than one component (some robots never "
        "came within r_v of the rest). Fragmented runs are left out of means and ratios, and counted.",
        "",
        f"**Code.** {c1.config.get('package', 'swarm-env')} {c1.config.get('version', '?')}, commit "
        f"`{(commit or 'unknown')[:12]}`. **Wall time** of the sweeps as they last ran: {total:.0f} s in all "
        f"(per sweep, with the 1-minute load average: [timings.json]({rep.link(timings_path)})).",
        "",
        "## Verdict at a glance",
        "",
        *_table(["claim (paper)", "measured here", "criterion", "reproduces?"], rep.verdicts),
        "",
    ]
    text = "\n".join(head + body).rstrip() + "\n"
    if write:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return text
