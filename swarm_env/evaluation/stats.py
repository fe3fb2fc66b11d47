"""Aggregate statistics of an RL evaluation in the field's practice (rliable, BenchMARL): the
interquartile mean (IQM) with a percentile bootstrap interval, the paired difference to a baseline
on common start states, learning curves with bands, and a Markdown table.

The input is the evaluation frame, one row per (controller, run, gamma, episode): ``run`` labels a
training run (one value for a hand-written controller), ``gamma`` is NaN for "no filter", and
episode k starts from the same state for every controller and run (common random numbers).

The bootstrap is written here on numpy rather than taken from the ``rliable`` package: rliable
1.2.0 does not import with the pandas 3 of this project (its dependency ``arch`` 7.2.0 fails at
import, ``deprecate_kwarg() missing 1 required positional argument``), it loops over the
replicates in Python, and its stratified bootstrap resamples runs independently within each task,
which is not the crossed (runs x start states) design of this evaluation; see
:func:`stratified_bootstrap`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_env.evaluation.results import finish_figure, series_style

__all__ = [
    "SUMMARY_COLUMNS",
    "iqm",
    "markdown_table",
    "plot_learning_curves",
    "plot_success_vs_gamma",
    "stratified_bootstrap",
    "summarize",
]

#: Columns of :func:`summarize`'s frame, one row per (controller, gamma).
SUMMARY_COLUMNS = [
    "controller",
    "gamma",
    "condition",
    "n_runs",
    "n_episodes",
    "iqm",
    "ci_low",
    "ci_high",
    "mean",
    "diff",
    "diff_low",
    "diff_high",
]

#: Largest number of resampled scores held at once (replicates are processed in chunks of this size).
_CHUNK_ELEMENTS = 1 << 22


def iqm(x: Any, axis: int | None = None) -> Any:
    """The interquartile mean: the mean of the middle 50 % of the scores (25 % trimmed at each end),
    rliable's ``aggregate_iqm``, i.e. ``scipy.stats.trim_mean(x, 0.25)`` on the flattened scores
    (``axis=None``) or along ``axis``."""
    from scipy.stats import trim_mean  # lazily, as the package imports scipy elsewhere: not needed to import the module

    return trim_mean(np.asarray(x, dtype=float), 0.25, axis=axis)


def _check_scores(scores: Any) -> np.ndarray:
    arr = np.asarray(scores, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f"scores must be a 2-d (runs, episodes) matrix, got {arr.ndim} dimension(s)")
    if arr.size == 0:
        raise ValueError(f"scores must not be empty, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("scores must be finite (no NaN or inf)")
    return arr


def _crossed_indices(rng: np.random.Generator, n: int, runs: int, episodes: int) -> np.ndarray:
    """Flat indices into a (runs, episodes) matrix for ``n`` crossed bootstrap replicates: each draws
    ``episodes`` start states and ``runs`` runs with replacement, and takes every (run, episode) pair."""
    r = rng.integers(0, runs, size=(n, runs, 1))
    e = rng.integers(0, episodes, size=(n, 1, episodes))
    return (r * episodes + e).reshape(n, runs * episodes)


def stratified_bootstrap(
    scores: Any,
    statistic: Callable[..., Any] = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> tuple[float, float, float]:
    """``(estimate, low, high)``: ``statistic`` of a (runs, episodes) score matrix and its percentile
    bootstrap interval at ``confidence``.

    Each replicate resamples the episodes (start states) with replacement and the runs with
    replacement and scores every (resampled run, resampled episode) pair, so a one-run controller
    still gets an interval from its episodes, and one with several runs also carries the spread
    between training seeds. ``statistic(values, axis=-1)`` reduces the flattened scores of a
    replicate (``iqm`` and ``np.mean`` do). Seeded: the same ``seed`` gives the same interval.

    The scheme is written by hand because ``scipy.stats.bootstrap`` resamples the observations
    along one axis (or the same indices for paired samples) and has no two-factor scheme. Runs are
    drawn once per replicate and shared by all its episodes (crossed), not drawn anew within each
    episode as rliable's stratified bootstrap does per task: a run is one trained policy evaluated on
    every start state, and redrawing it per episode would average its seed effect away over the
    episodes and give an interval that narrows with episodes even when the seeds disagree.
    """
    arr = _check_scores(scores)
    if isinstance(reps, bool) or not isinstance(reps, int | np.integer) or reps < 1:
        raise ValueError(f"reps must be an integer >= 1, got {reps!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    if not callable(statistic):
        raise TypeError(f"statistic must be callable, got {statistic!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    runs, episodes = arr.shape
    flat = arr.ravel()
    estimate = float(statistic(flat[None, :], axis=-1)[0])
    chunk = max(1, _CHUNK_ELEMENTS // flat.size)
    # Vectorized over the replicates of a chunk; the chunks only bound the memory of the resampled scores.
    parts = []
    for start in range(0, int(reps), chunk):
        idx = _crossed_indices(rng, min(chunk, int(reps) - start), runs, episodes)
        parts.append(np.asarray(statistic(flat[idx], axis=-1), dtype=float))
    values = np.concatenate(parts)
    alpha = 100.0 * (1.0 - float(confidence)) / 2.0
    low, high = np.percentile(values, [alpha, 100.0 - alpha])
    return estimate, float(low), float(high)


def _gamma_key(gamma: Any) -> float:
    """A sortable, comparable gamma: NaN ("no filter") as -inf, so it sorts first and matches itself."""
    g = float(gamma)
    return -np.inf if np.isnan(g) else g


def _matrix(group: pd.DataFrame, metric: str, where: str) -> pd.DataFrame:
    """The (run, episode) table of ``metric`` for one (controller, gamma); every run must have the same episodes."""
    if group.duplicated(["run", "episode"]).any():
        raise ValueError(f"df: {where} has more than one row for a (run, episode)")
    table = group.pivot(index="run", columns="episode", values=metric).astype(float)
    if table.isna().any().any():
        raise ValueError(f"df: {where}: every run must have a finite {metric!r} on the same episodes")
    return table


def _check_frame(df: Any, metric: str, baseline: str | None) -> pd.DataFrame:
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"df must be a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in ("controller", "run", "gamma", "episode", metric) if c not in df.columns]
    if missing:
        raise ValueError(f"df lacks the column(s) {missing} (metric={metric!r})")
    if df.empty:
        raise ValueError("df must not be empty")
    if baseline is not None and not isinstance(baseline, str):
        raise TypeError(f"baseline must be a controller name or None, got {baseline!r}")
    out = df.assign(gamma=df["gamma"].astype(float), run=df["run"].fillna("").astype(str))
    return out.assign(_g=out["gamma"].map(_gamma_key))


def summarize(
    df: pd.DataFrame, metric: str = "success", baseline: str | None = "base", reps: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """Per (controller, gamma): runs, episodes, the IQM of ``metric`` over all (run, episode) scores
    with its bootstrap interval (:func:`stratified_bootstrap`), the mean, and the paired difference
    to ``baseline`` at the same gamma: per run and episode the score minus the baseline's score on
    that episode (the mean over the baseline's runs if it has several), its mean (``diff``) and
    interval (``diff_low``, ``diff_high``, same scheme). The difference is NaN where the baseline
    has no rows at that gamma; only the episodes both have count. Rows in the controllers' order
    of appearance, then by gamma with "no filter" (NaN) first; the metric is in ``attrs["metric"]``."""
    frame = _check_frame(df, metric, baseline)
    base = {} if baseline is None else {
        g: _matrix(grp, metric, f"baseline {baseline!r} at gamma {grp['gamma'].iloc[0]}").mean(axis=0)
        for g, grp in frame[frame["controller"] == baseline].groupby("_g")
    }  # fmt: skip
    rows = []
    order = {name: i for i, name in enumerate(pd.unique(frame["controller"]))}
    for (name, gkey), grp in frame.groupby(["controller", "_g"], sort=False):
        table = _matrix(grp, metric, f"controller {name!r} at gamma {grp['gamma'].iloc[0]}")
        est, lo, hi = stratified_bootstrap(table.to_numpy(), iqm, reps=reps, seed=seed)
        diff = (np.nan, np.nan, np.nan)
        ref = base.get(gkey)
        if ref is not None:
            common = table.columns.intersection(ref.index)
            if len(common):
                paired = table[common].to_numpy() - ref[common].to_numpy()[None, :]
                diff = stratified_bootstrap(paired, np.mean, reps=reps, seed=seed)
        conditions = sorted({str(c) for c in grp["condition"].dropna()}) if "condition" in grp else []
        rows.append({
            "controller": name, "gamma": grp["gamma"].iloc[0], "condition": "/".join(conditions) or None,
            "n_runs": table.shape[0], "n_episodes": table.shape[1], "iqm": est, "ci_low": lo, "ci_high": hi,
            "mean": float(table.to_numpy().mean()), "diff": diff[0], "diff_low": diff[1], "diff_high": diff[2],
            "_order": order[name], "_g": gkey,
        })  # fmt: skip
    out = pd.DataFrame(rows).sort_values(["_order", "_g"], kind="stable").drop(columns=["_order", "_g"])
    out = out.reset_index(drop=True)[SUMMARY_COLUMNS]
    out.attrs["metric"] = metric
    return out


def _gamma_label(gamma: Any) -> str:
    return "no filter" if pd.isna(gamma) else f"gamma={float(gamma):g}"


def _curve_band(per_run: pd.DataFrame, metric: str, reps: int, seed: int) -> tuple[pd.DataFrame, str]:
    """IQM over runs at each timestep with a band: the bootstrap interval over runs (>= 3 runs at
    every timestep) or the min-max across runs (fewer, where a bootstrap of 1-2 values says nothing)."""
    n_runs = int(per_run.groupby("timesteps")["run"].nunique().min())
    rows = []
    for t, g in per_run.groupby("timesteps"):
        vals = g[metric].to_numpy(dtype=float)
        if n_runs >= 3:
            est, lo, hi = stratified_bootstrap(vals[:, None], iqm, reps=reps, seed=seed)
        else:
            est, lo, hi = float(iqm(vals)), float(vals.min()), float(vals.max())
        rows.append((t, est, lo, hi))
    band = "95 % bootstrap CI over runs" if n_runs >= 3 else "min-max over runs"
    return pd.DataFrame(rows, columns=["timesteps", "iqm", "low", "high"]), band


def plot_learning_curves(
    curves: pd.DataFrame,
    path: str | Path | None = None,
    metric: str = "success",
    title: str | None = None,
    by_gamma: bool | None = None,
    reps: int = 2000,
    seed: int = 0,
) -> Any:
    """IQM of ``metric`` over training runs against training timesteps, one line per label (the
    ``controller`` column, or ``algorithm``) with a band (legend says which: bootstrap interval over
    runs, or min-max across seeds with < 3 runs). A run's value at a timestep is its mean over the
    evaluated gammas (and episodes), or, with ``by_gamma`` (default: when a label has at most 3
    gammas), one line per gamma. Returns the figure; saved as a PNG when ``path`` is given."""
    import matplotlib.pyplot as plt

    if not isinstance(curves, pd.DataFrame) or curves.empty:
        raise ValueError("curves must be a non-empty pandas DataFrame")
    label = "controller" if "controller" in curves.columns else "algorithm"
    missing = [c for c in (label, "run", "timesteps", "gamma", metric) if c not in curves.columns]
    if missing:
        raise ValueError(f"curves lacks the column(s) {missing} (a label column is 'controller' or 'algorithm')")
    data = curves.assign(gamma=curves["gamma"].astype(float), _g=curves["gamma"].astype(float).map(_gamma_key))
    data[metric] = data[metric].astype(float)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    drawn_lines = 0
    for name, grp in data.groupby(label, sort=False):
        split = grp["_g"].nunique() <= 3 if by_gamma is None else bool(by_gamma)
        if split:
            parts = [(f"{name}, {_gamma_label(g['gamma'].iloc[0])}", g) for _, g in grp.groupby("_g")]
        else:
            parts = [(str(name), grp)]
        for text, part in parts:
            per_run = part.groupby(["run", "timesteps"], as_index=False)[metric].mean()
            line, band = _curve_band(per_run, metric, reps, seed)
            style = series_style(drawn_lines)
            drawn_lines += 1
            ax.plot(line["timesteps"], line["iqm"], markersize=3, label=f"{text} ({band})", **style)
            ax.fill_between(line["timesteps"], line["low"], line["high"], color=style["color"], alpha=0.2)
    ax.set_xlabel("training timesteps")
    ax.set_ylabel(f"IQM {metric}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return finish_figure(fig, path, title)


def _check_summary(summary: Any) -> pd.DataFrame:
    if not isinstance(summary, pd.DataFrame) or summary.empty:
        raise ValueError("summary must be a non-empty DataFrame from summarize()")
    missing = [c for c in SUMMARY_COLUMNS if c not in summary.columns]
    if missing:
        raise ValueError(f"summary lacks the column(s) {missing}: pass the frame summarize() returns")
    return summary


def plot_success_vs_gamma(summary: pd.DataFrame, path: str | Path | None = None, title: str | None = None) -> Any:
    """The IQM (of the summarized metric, success by default) against the CBF gamma, one line per
    controller with its bootstrap interval as error bars, on a log gamma axis; "no filter" (NaN
    gamma) is drawn a decade below the smallest gamma and labelled so. Returns the figure."""
    import matplotlib.pyplot as plt

    summary = _check_summary(summary)
    finite = summary["gamma"].astype(float).dropna()
    none_x = float(finite[finite > 0].min()) / 10.0 if (finite > 0).any() else 1.0
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for i, (name, g) in enumerate(summary.groupby("controller", sort=False)):
        x = g["gamma"].astype(float).fillna(none_x).to_numpy()
        y = g["iqm"].to_numpy(dtype=float)
        err = np.vstack([y - g["ci_low"].to_numpy(dtype=float), g["ci_high"].to_numpy(dtype=float) - y])
        ax.errorbar(x, y, yerr=np.clip(err, 0.0, None), capsize=3, label=str(name), **series_style(i))
    ax.set_xscale("log")
    ticks = sorted({none_x if pd.isna(v) else float(v) for v in summary["gamma"]})
    ax.set_xticks(ticks, ["no filter" if t == none_x and summary["gamma"].isna().any() else f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("CBF gamma")
    ax.set_ylabel(f"IQM {summary.attrs.get('metric', 'success')} (95 % bootstrap CI)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return finish_figure(fig, path, title)


def markdown_table(summary: pd.DataFrame, digits: int = 3) -> str:
    """The summary as a Markdown table: per (controller, gamma) the runs and episodes, the IQM
    ``iqm [ci_low, ci_high]``, the mean, and the paired difference to the baseline ``diff [lo, hi]``
    ("-" where there is none)."""
    summary = _check_summary(summary)

    def num(v: Any, sign: str = "") -> str:
        return f"{float(v):{sign}.{digits}f}"

    metric = summary.attrs.get("metric", "score")
    lines = [
        f"| controller | gamma | runs | episodes | IQM {metric} [95 % CI] | mean | paired diff to baseline [95 % CI] |",
        "| --- | --- | ---: | ---: | --- | ---: | --- |",
    ]
    for r in summary.itertuples(index=False):
        gamma = "no filter" if pd.isna(r.gamma) else f"{float(r.gamma):g}"
        diff = "-" if pd.isna(r.diff) else f"{num(r.diff, '+')} [{num(r.diff_low, '+')}, {num(r.diff_high, '+')}]"
        lines.append(
            f"| {r.controller} | {gamma} | {r.n_runs} | {r.n_episodes} | {num(r.iqm)} [{num(r.ci_low)}, {num(r.ci_high)}]"
            f" | {num(r.mean)} | {diff} |"
        )
    return "\n".join(lines) + "\n"
