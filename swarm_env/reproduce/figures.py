"""The report's figures that are not a sweep's own plot (:meth:`SweepResult.plot
<swarm_env.evaluation.SweepResult.plot>` draws each case's frequency response): the no-CBF curves
of several sweeps, the time series of Figs. 3-4, and the swarm's extent at low frequency."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from swarm_env.evaluation.results import SweepResult, controller_style
from swarm_env.reproduce.plan import TIMESERIES_PERIODS
from swarm_env.reproduce.statistics import means

__all__ = ["plot_curves", "plot_extent", "plot_timeseries"]


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_curves(curves: list[tuple[str, SweepResult, str]], path: Path, title: str, quantity: str = "rho_Tf") -> None:
    """One panel: the no-CBF curve of several sweeps (label, result, colour)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, res, color in curves:
        y = means(res, quantity)["none"].dropna()
        ax.loglog(y.index, y.to_numpy(), marker="o", markersize=3, color=color, label=label)
    ax.set(xlabel="omega = 2 pi / T_f (rad/s)", ylabel=f"{quantity}, no CBF (mean)", title=title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def _styles(series: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Each controller of a time series with its plot style, no CBF first, then by gamma (its ``gamma`` column)."""
    first = series.drop_duplicates("controller")
    gammas = {str(c): None if pd.isna(g) else float(g) for c, g in zip(first["controller"], first["gamma"])}
    order = {c: -1.0 if g is None else g for c, g in gammas.items()}
    return {n: controller_style(n, gammas[n]) for n in sorted(order, key=order.__getitem__)}


def plot_timeseries(root: Path, figs: Path) -> None:
    """Figs. 3 and 4 from ``root/timeseries/`` into ``figs``; nothing when the series are not there
    (they are regenerable and not kept in git: the figures already drawn are kept)."""
    if not all((root / "timeseries" / f"case1_T{p:g}.csv").exists() for p in TIMESERIES_PERIODS):
        return
    data = {p: pd.read_csv(root / "timeseries" / f"case1_T{p:g}.csv") for p in TIMESERIES_PERIODS}
    style = _styles(data[8.0])
    _plot_min_distance(data[8.0], style, figs / "fig3_min_distance_T8.png")
    _plot_aspect_ratio(data, style, figs / "fig4_rho_T0.5_T2.png")


def _plot_min_distance(series: pd.DataFrame, style: dict[str, dict[str, Any]], path: Path) -> None:
    """Fig. 3: the minimum distance at T_f = 8 s, and a zoom around r_s."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax in axes:
        for n, st in style.items():
            g = series[series["controller"] == n]
            ax.plot(g["t"], g["min_distance"], label=n, **st)
        ax.axhline(0.8, color="green", linewidth=1.5, label="r_s = 0.8")
        ax.set(xlabel="t (s)", ylabel="minimum inter-robot distance (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title("Case 1, T_f = 8 s, trial 0 (cf. paper Fig. 3)")
    axes[1].set(ylim=(0.78, 0.83), title="zoom around r_s")
    axes[0].legend(fontsize=7, ncol=2)
    _save(fig, path)


def _plot_aspect_ratio(data: dict[float, pd.DataFrame], style: dict[str, dict[str, Any]], path: Path) -> None:
    """Fig. 4: the aspect ratio at T_f = 0.5 s and 2 s."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, p in zip(axes, (0.5, 2.0)):
        for n, st in style.items():
            g = data[p][data[p]["controller"] == n]
            ax.plot(g["t"], g["rho"], label=n, **st)
        ax.set(xlabel="t (s)", ylabel="rho = l_y / l_x", title=f"Case 1, T_f = {p:g} s, trial 0 (cf. paper Fig. 4)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    _save(fig, path)


def plot_extent(results: dict[str, SweepResult], path: Path) -> None:
    """The largest extent over the run without CBF (median over trials), one curve per sweep."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (label, res), color in zip(results.items(), ("tab:blue", "tab:orange", "tab:red")):
        rows = res.rows[res.rows["controller"] == "none"]
        y = rows.groupby("omega")["max_extent"].median()
        ax.loglog(y.index, y.to_numpy(), marker="o", markersize=3, color=color, label=label)
    ax.set(xlabel="omega (rad/s)", ylabel="max extent over the run, no CBF (median, m)", title="tearing at low frequency")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)
