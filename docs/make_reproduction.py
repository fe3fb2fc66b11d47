"""Regenerate every number and figure of docs/reproduction.md with one command.

    python docs/make_reproduction.py [--trials N] [--quick] [--no-progress]

Runs, through the public API of ``swarm_env.evaluation``:

(a) the paper's frequency-response sweep (section 4, Figs. 5-7) for Cases 1, 2 and 3: no CBF plus
    gamma in {0.1, 0.5, 1, 5, 10, 20, 100}, the 15 default omegas, ``--trials`` random initial
    perturbations each -> docs/results/caseN/{results.csv, run.json},
    docs/figures/caseN_frequency_response.png; plus a min-distance sweep at T_f = 8 s (Fig. 3's
    forcing) over the same trials -> docs/results/case1_T8/;
(b) the time-domain figures of Case 1 (trial 0): minimum distance at T_f = 8 s (Fig. 3) and rho(t) at
    T_f = 0.5 s and 2 s (Fig. 4) -> docs/figures/fig3_*.png, fig4_*.png (data in docs/results/timeseries/);
(c) alternative readings of the model on Case 1 with controllers none, gamma=0.5, gamma=5, the same
    omegas and fewer trials: an unforced control (A = 1e-9), un-normalised gradient (A = 0.01 as in
    Table 1, and A = lambda / 2 pi, which makes max |f_P| = k_P as in the normalised reading), a
    4 x 5 grid (4 columns, 5 rows), a hexagonal layout, and other observation windows for eq. (20)
    (first and second forcing period instead of the last one, from recorded rho(t)) -> docs/results/alt_*/;
(d) the low-frequency tearing check: max_extent (largest of l_x, l_y over the run) against omega.

Finally writes docs/results/summary.md (every table the report quotes, computed from the CSVs) and
docs/results/timings.json. Each sweep is resumable: rerunning skips the rows already in results.csv.
``--quick`` writes to docs/quick/ instead (5 omegas, 1 trial; a smoke test of the pipeline).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from swarm_env import SwarmConfig
from swarm_env.evaluation import (
    DEFAULT_OMEGAS,
    PAPER_GAMMAS,
    SweepResult,
    frequency_sweep,
    lockin,
    paper_controllers,
    resolve_controllers,
    rho_Tf,
    run_duration,
    simulate,
    timeseries,
)
from swarm_env.evaluation.sweep import initial_positions

DOCS = Path(__file__).resolve().parent
CASES = (1, 2, 3)
CASE_TITLES = {
    1: "Case 1: 20 robots, 5x4 grid, eta = 20",
    2: "Case 2: 36 robots, 9x4 grid, eta = 20",
    3: "Case 3: 20 robots, 5x4 grid, eta = 5",
}
ALT_GAMMAS = (None, 0.5, 5.0)
#: lambda / (2 pi): with the un-normalised gradient, max |grad c| = A 2 pi / lambda = 1, so max |f_P| = k_P.
A_UNIT_GRADIENT = 32.0 / (2 * math.pi)
ALTERNATIVES = {
    # control run: practically no forcing (A must be > 0). What rho_Tf measures when nothing drives the
    # swarm: the relaxation of the random initial perturbation that is still going on in the window.
    "alt_unforced_A1e-9": dict(normalize_gradient=False, A=1e-9),
    "alt_unnormalised_A0.01": dict(normalize_gradient=False),
    "alt_unnormalised_A5.093": dict(normalize_gradient=False, A=A_UNIT_GRADIENT),
    "alt_grid_4x5": dict(layout_shape=(4, 5)),
    "alt_hexagonal": dict(layout="hexagonal"),
}


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def ctrl_order(names) -> list[str]:
    def key(n: str) -> float:
        return -1.0 if n == "none" else float(n.split("=")[1])

    return sorted(set(names), key=key)


def select(rows: pd.DataFrame, controllers, omegas, trials: int) -> pd.DataFrame:
    """Rows of exactly this design (a resumed folder may hold more trials than asked for)."""
    om = np.round(np.asarray(omegas, float), 6)
    keep = (
        rows["controller"].isin(list(controllers)) & np.isin(np.round(rows["omega"].to_numpy(), 6), om) & (rows["trial"] < trials)
    )
    return rows[keep].copy()


# ---------------------------------------------------------------------------------------------- tables
def fmt(m: float, s: float, digits: int = 4, sci: bool = False) -> str:
    if sci:
        return f"{m:.3e} ± {s:.1e}"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def mean_std_table(rows: pd.DataFrame, col: str = "rho_Tf", digits: int = 4) -> str:
    """Markdown table: omega down, controllers across, 'mean ± std' over trials."""
    g = rows.groupby(["omega", "controller"])[col].agg(["mean", "std", "count"])
    ctrls = ctrl_order(rows["controller"])
    sci = bool(np.nanmax(np.abs(g["mean"].to_numpy())) < 0.01)  # tiny responses: scientific notation
    lines = ["| omega (rad/s) | T_f (s) | " + " | ".join(ctrls) + " |", "|---" * (len(ctrls) + 2) + "|"]
    for w in sorted(rows["omega"].unique()):
        cells = [
            fmt(g.loc[(w, c), "mean"], np.nan_to_num(g.loc[(w, c), "std"]), digits, sci) if (w, c) in g.index else "-"
            for c in ctrls
        ]
        lines.append(f"| {w:.3f} | {2 * math.pi / w:.2f} | " + " | ".join(cells) + " |")
    n = int(g["count"].min())
    return "\n".join(lines) + f"\n\n(mean ± sample std over {n} trials per cell)\n"


def ratio_table(rows: pd.DataFrame, col: str = "rho_Tf") -> tuple[str, pd.DataFrame]:
    """rho(gamma)/rho(none) of the trial means, per omega; summarised as mean, min, max over omegas."""
    m = rows.groupby(["controller", "omega"])[col].mean().unstack("omega")
    ratio = m.div(m.loc["none"], axis=1)
    ctrls = [c for c in ctrl_order(rows["controller"]) if c != "none"]
    lines = [
        f"| controller | mean ratio {col}(gamma)/{col}(none) over omegas | min | max | omega of min |",
        "|---|---|---|---|---|",
    ]
    for c in ctrls:
        r = ratio.loc[c]
        lines.append(f"| {c} | {r.mean():.4f} | {r.min():.4f} | {r.max():.4f} | {r.idxmin():.3f} |")
    return "\n".join(lines) + "\n", ratio


def ratio_by_omega_table(rows: pd.DataFrame, col: str = "rho_Tf") -> str:
    """Markdown table of mean(col | gamma) / mean(col | none) at every omega."""
    _, ratio = ratio_table(rows, col)
    ctrls = [c for c in ctrl_order(rows["controller"]) if c != "none"]
    lines = ["| omega (rad/s) | " + " | ".join(ctrls) + " |", "|---" * (len(ctrls) + 1) + "|"]
    for w in ratio.columns:
        lines.append(f"| {w:.3f} | " + " | ".join(f"{ratio.loc[c, w]:.3f}" for c in ctrls) + " |")
    return "\n".join(lines) + "\n"


#: the wavelength lambda of eq. (19) (m): a swarm longer than this has pieces beyond x = +-lambda/2, where
#: grad c changes sign and the field no longer brings them back (disintegration, not deformation).
DISINTEGRATED_EXTENT = 32.0


def intact_section(rows: pd.DataFrame) -> list[str]:
    """Deviation ratios and curve shape over the omegas where no no-CBF run disintegrated."""
    none_ext = rows[rows["controller"] == "none"].groupby("omega")["max_extent"].max()
    bad = none_ext[none_ext > DISINTEGRATED_EXTENT].index.to_numpy()
    if not len(bad):
        return []
    sub = rows[~np.isin(rows["omega"].to_numpy(), bad)]
    return [
        f"Excluding the omegas where the no-CBF swarm disintegrated (max extent > {DISINTEGRATED_EXTENT:g} m: "
        f"omega = {', '.join(f'{w:.3f}' for w in bad)}):",
        "",
        "rho_Tf: " + shape_summary(sub, "rho_Tf"),
        "",
        "lock-in gain: " + shape_summary(sub, "gain"),
        "",
        ratio_table(sub, "rho_Tf")[0],
        ratio_table(sub, "gain")[0],
    ]


def shape_summary(rows: pd.DataFrame, col: str = "rho_Tf", controller: str = "none") -> str:
    """Where the curve peaks, whether it is monotone, and its local maxima (of trial means)."""
    g = rows[rows["controller"] == controller].groupby("omega")[col].agg(["mean", "std"]).sort_index()
    w, y, s = g.index.to_numpy(), g["mean"].to_numpy(), np.nan_to_num(g["std"].to_numpy())
    k = int(np.argmax(y))
    d = np.diff(y)
    interior = [i for i in range(1, len(y) - 1) if y[i] > y[i - 1] and y[i] > y[i + 1]]
    out = [
        f"argmax at omega = {w[k]:.3f} rad/s ({col} = {y[k]:.4g}); value at omega = {w[0]:.3f}: {y[0]:.4g}, "
        f"at omega = {w[-1]:.3f}: {y[-1]:.4g}.",
        f"{int((d < 0).sum())} of {len(d)} steps between neighbouring omegas go down, {int((d > 0).sum())} go up.",
    ]
    if interior:
        desc = ", ".join(f"{w[i]:.3f} ({y[i]:.4g}, neighbours {y[i - 1]:.4g} / {y[i + 1]:.4g}, std {s[i]:.2g})" for i in interior)
        out.append(f"interior local maxima of the mean: {desc}.")
    else:
        out.append("no interior local maximum.")
    return " ".join(out)


# ---------------------------------------------------------------------------------------------- stages
def run_case_sweeps(root: Path, figs: Path, omegas, trials: int, seed: int, progress: bool, timings: dict) -> dict:
    out = {}
    for case in CASES:
        t0 = time.perf_counter()
        log(f"sweep case {case}: {len(omegas)} omegas x 8 controllers x {trials} trials")
        res = frequency_sweep(
            paper_controllers(),
            case=case,
            omegas=omegas,
            trials=trials,
            seed=seed,
            out=root / f"case{case}",
            progress=progress,
        )
        rows = select(res.rows, paper_controllers().keys(), omegas, trials)
        SweepResult(rows, res.config).plot(
            figs / f"case{case}_frequency_response.png",
            quantities=("rho_Tf", "gain", "min_distance"),
            title=CASE_TITLES[case],
        )
        timings[f"sweep_case{case}_s"] = round(time.perf_counter() - t0, 1)
        log(f"sweep case {case} done in {timings[f'sweep_case{case}_s']} s ({len(rows)} rows)")
        out[case] = rows
    return out


def run_T8_sweep(root: Path, trials: int, seed: int, progress: bool, timings: dict) -> pd.DataFrame:
    t0 = time.perf_counter()
    w8 = 2 * math.pi / 8.0
    log("min-distance sweep at T_f = 8 s (case 1, all controllers)")
    res = frequency_sweep(
        paper_controllers(), case=1, omegas=[w8], trials=trials, seed=seed, out=root / "case1_T8", progress=progress
    )
    timings["sweep_case1_T8_s"] = round(time.perf_counter() - t0, 1)
    return select(res.rows, paper_controllers().keys(), [w8], trials)


def run_timeseries(root: Path, figs: Path, seed: int, timings: dict) -> dict[float, pd.DataFrame]:
    t0 = time.perf_counter()
    ts_dir = root / "timeseries"
    ts_dir.mkdir(parents=True, exist_ok=True)
    r_s = SwarmConfig.paper_case(1).r_s
    data = {}
    for period in (8.0, 0.5, 2.0):
        path = ts_dir / f"case1_T{period:g}.csv"
        if path.exists():
            df = pd.read_csv(path)
        else:
            log(f"timeseries case 1, T_f = {period:g} s")
            df = timeseries(paper_controllers(), case=1, period=period, trial=0, seed=seed)
            df.to_csv(path, index=False)
        data[period] = df
    cmap = plt.get_cmap("viridis")
    names = ctrl_order(data[8.0]["controller"])

    def style(name: str, k: int) -> dict:
        if name == "none":
            return dict(color="tab:cyan", linestyle="--", linewidth=1.4)
        return dict(color=cmap((k - 1) / max(len(names) - 2, 1)), linewidth=1.0)

    # Fig. 3: min distance, full and zoomed
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for k, name in enumerate(names):
        g = data[8.0][data[8.0]["controller"] == name]
        for ax in axes:
            ax.plot(g["t"], g["min_distance"], label=name, **style(name, k))
    for ax in axes:
        ax.axhline(r_s, color="green", linewidth=1.5, label="r_s = 0.8")
        ax.set(xlabel="t (s)", ylabel="minimum inter-robot distance (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title("Case 1, T_f = 8 s, trial 0 (cf. paper Fig. 3)")
    axes[1].set_ylim(0.78, 0.83)
    axes[1].set_title("zoom around r_s")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(figs / "fig3_min_distance_T8.png", dpi=110)
    plt.close(fig)

    # Fig. 4: rho(t) at T_f = 0.5 and 2 s
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, period in zip(axes, (0.5, 2.0), strict=True):
        df = data[period]
        for k, name in enumerate(names):
            g = df[df["controller"] == name]
            st = style(name, k)
            if name == "none":
                st["color"] = "black"
            ax.plot(g["t"], g["rho"], label=name, **st)
        ax.set(xlabel="t (s)", ylabel="rho = l_y / l_x", title=f"Case 1, T_f = {period:g} s, trial 0 (cf. paper Fig. 4)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(figs / "fig4_rho_T0.5_T2.png", dpi=110)
    plt.close(fig)
    timings["timeseries_s"] = round(time.perf_counter() - t0, 1)
    return data


def run_alternatives(root: Path, omegas, trials: int, seed: int, progress: bool, timings: dict) -> dict:
    ctrls = paper_controllers(ALT_GAMMAS)
    out = {}
    for name, overrides in ALTERNATIVES.items():
        t0 = time.perf_counter()
        log(f"alternative {name}: {overrides}")
        res = frequency_sweep(
            ctrls, case=1, omegas=omegas, trials=trials, seed=seed, out=root / name, progress=progress, **overrides
        )
        out[name] = select(res.rows, ctrls.keys(), omegas, trials)
        timings[f"{name}_s"] = round(time.perf_counter() - t0, 1)
    return out


def run_window_alternative(root: Path, omegas, trials: int, seed: int, timings: dict) -> pd.DataFrame:
    """rho_Tf of eq. (20) with the observation window centred earlier, from recorded rho(t) (Case 1).

    T_o is not given in the paper. The package puts the window on the last forcing period of the run;
    here we also evaluate the first period [0, T_f] (T_o = T_f / 2, transient included) and the second
    [T_f, 2 T_f] (T_o = 1.5 T_f). Runs are grouped by duration and simulated in batches with
    ``simulate``; the last-period value reproduces the sweep's rho_Tf (same initial states).
    """
    path = root / "alt_window" / "results.csv"
    if path.exists():
        return pd.read_csv(path)
    t0 = time.perf_counter()
    path.parent.mkdir(parents=True, exist_ok=True)
    config = SwarmConfig.paper_case(1)
    ctrls = resolve_controllers(paper_controllers(ALT_GAMMAS))
    groups: dict[int, list] = {}
    for w in omegas:
        steps = math.ceil(run_duration(2 * math.pi / w) / config.T_c - 1e-9)
        for c in ctrls:
            for tr in range(trials):
                groups.setdefault(steps, []).append((c, float(w), tr))
    rows = []
    for steps, runs in sorted(groups.items()):
        log(f"window alternative: {len(runs)} runs of {steps} steps")
        pos0 = np.stack([initial_positions(config, seed, tr) for _, _, tr in runs])
        periods = np.array([2 * math.pi / w for _, w, _ in runs])
        trace = simulate(config, [c for c, _, _ in runs], periods, pos0, steps)
        for k, (c, w, tr) in enumerate(runs):
            T = periods[k]
            rho, t = trace.rho[k], trace.t
            gain, _ = lockin(rho, t, T)
            rows.append(
                {
                    "controller": c.name,
                    "gamma": c.gamma,
                    "omega": w,
                    "period": T,
                    "trial": tr,
                    "rho_Tf_last": rho_Tf(rho, t, T),
                    "rho_Tf_first": rho_Tf(rho, t, T, T_o=T / 2),
                    "rho_Tf_second": rho_Tf(rho, t, T, T_o=1.5 * T),
                    "gain": gain,
                    "rho_mean_last": float(rho[t >= t[-1] - T - 1e-9].mean()),
                }
            )
    df = pd.DataFrame(rows)
    df.to_csv(path, index=False)
    timings["alt_window_s"] = round(time.perf_counter() - t0, 1)
    return df


# ---------------------------------------------------------------------------------------------- figures
def plot_tearing(case_rows: dict, figs: Path) -> None:
    fig, axes = plt.subplots(1, len(case_rows), figsize=(5.2 * len(case_rows), 4), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for ax, (case, rows) in zip(axes[0], case_rows.items(), strict=True):
        names = ctrl_order(rows["controller"])
        for k, name in enumerate(names):
            g = rows[rows["controller"] == name].groupby("omega")["max_extent"].agg(["mean", "max"])
            color = "black" if name == "none" else cmap((k - 1) / max(len(names) - 2, 1))
            ax.semilogx(
                g.index,
                g["mean"],
                marker="o",
                markersize=3,
                color=color,
                linestyle="--" if name == "none" else "-",
                label=name,
            )
        ax.set(xlabel="omega (rad/s)", ylabel="max extent max_t max(l_x, l_y) (m)", title=CASE_TITLES[case])
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(figs / "tearing_max_extent.png", dpi=110)
    plt.close(fig)


def plot_alternatives(base_rows: pd.DataFrame, alt_rows: dict, window: pd.DataFrame, figs: Path) -> None:
    panels = [("base model (normalised gradient, 5x4 grid)", base_rows, "rho_Tf")]
    panels += [(name.removeprefix("alt_"), rows, "rho_Tf") for name, rows in alt_rows.items()]
    panels += [
        ("window: first period [0, T_f]", window, "rho_Tf_first"),
        ("window: second period [T_f, 2 T_f]", window, "rho_Tf_second"),
        ("lock-in gain (no window)", base_rows, "gain"),
    ]
    ncols = 4
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.7 * nrows), squeeze=False)
    colors = {"none": "black", "gamma=0.5": "tab:orange", "gamma=5": "tab:blue"}
    for ax, (title, rows, col) in zip(axes.flat, panels, strict=False):  # spare panels stay empty
        for name in ctrl_order(rows["controller"]):
            g = rows[rows["controller"] == name].groupby("omega")[col].agg(["mean", "std"])
            ax.semilogx(
                g.index,
                g["mean"],
                marker="o",
                markersize=3,
                color=colors.get(name),
                linestyle="--" if name == "none" else "-",
                label=name,
            )
            ax.fill_between(
                g.index,
                g["mean"] - g["std"].fillna(0),
                g["mean"] + g["std"].fillna(0),
                color=colors.get(name),
                alpha=0.15,
            )
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("omega (rad/s)")
        ax.set_ylabel(col)
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Case 1 under alternative readings of the model (mean ± std over trials)")
    fig.tight_layout()
    fig.savefig(figs / "alternatives_case1.png", dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------- summary
def overview_table(base: pd.DataFrame, alt_rows: dict, window: pd.DataFrame) -> list[str]:
    """One row per reading: the no-CBF curve at a few omegas, where it peaks, and the CBF ratios."""
    show = (0.1, 0.372759, 1.0, 10.0)
    readings = [("base model (paper's literal reading)", base, "rho_Tf")]
    readings += [(n.removeprefix("alt_"), r, "rho_Tf") for n, r in alt_rows.items()]
    readings += [
        ("window: first period", window, "rho_Tf_first"),
        ("window: second period", window, "rho_Tf_second"),
        ("lock-in gain (base model)", base, "gain"),
    ]
    head = " | ".join(f"none at {w:g}" for w in show)
    L = [
        "### overview of the readings (none: mean ± std over trials of the quantity named)",
        "",
        f"| reading | quantity | {head} | argmax omega (none) | interior local max? | "
        "mean ratio gamma=0.5 / none | mean ratio gamma=5 / none |",
        "|---" * (len(show) + 6) + "|",
    ]
    for name, rows, col in readings:
        g = rows[rows["controller"] == "none"].groupby("omega")[col].agg(["mean", "std"])
        g.index = np.round(g.index.to_numpy(), 6)
        sci = bool(g["mean"].abs().max() < 0.01)
        cells = [fmt(g.loc[w, "mean"], g.loc[w, "std"], 4, sci) if w in g.index else "-" for w in show]
        y = g["mean"].to_numpy()
        interior = [f"{g.index[i]:.3f}" for i in range(1, len(y) - 1) if y[i] > y[i - 1] and y[i] > y[i + 1]]
        _, ratio = ratio_table(rows, col)
        L.append(
            f"| {name} | {col} | " + " | ".join(cells) + f" | {g['mean'].idxmax():.3f} | "
            f"{', '.join(interior) if interior else 'no'} | {ratio.loc['gamma=0.5'].mean():.4f} | "
            f"{ratio.loc['gamma=5'].mean():.4f} |"
        )
    return [*L, ""]


def write_summary(path: Path, args, case_rows, t8, ts, alt_rows, window, alt_omegas, alt_trials, timings) -> None:
    L = [
        f"# Reproduction summary (generated by docs/make_reproduction.py, {time.strftime('%Y-%m-%d %H:%M')})",
        "",
        f"trials = {args.trials} per (controller, omega) for the case sweeps; seed = {args.seed}; "
        f"alternatives: {alt_trials} trials at omegas {', '.join(f'{w:.3f}' for w in alt_omegas)}.",
        "",
    ]
    for case, rows in case_rows.items():
        L += [
            f"## {CASE_TITLES[case]}",
            "",
            "### rho_Tf (eq. 20, last forcing period of the run)",
            "",
            mean_std_table(rows, "rho_Tf"),
            "### shape of the no-CBF curve",
            "",
            "rho_Tf: " + shape_summary(rows, "rho_Tf"),
            "",
            "lock-in gain: " + shape_summary(rows, "gain"),
            "",
            "### deviation from no CBF (ratio of trial means, per omega)",
            "",
            ratio_table(rows, "rho_Tf")[0],
            ratio_table(rows, "gain")[0],
            "per omega, rho_Tf(gamma) / rho_Tf(none):",
            "",
            ratio_by_omega_table(rows, "rho_Tf"),
            *intact_section(rows),
            "### lock-in gain (first harmonic of rho)",
            "",
            mean_std_table(rows, "gain"),
            "### min distance over the run (m)",
            "",
            mean_std_table(rows, "min_distance"),
            "### max extent max_t max(l_x, l_y) (m) (tearing check)",
            "",
            mean_std_table(rows, "max_extent", 2),
            "### fallback fraction (robot-steps whose QP used the fallback)",
            "",
            mean_std_table(rows, "fallback_fraction", 6),
        ]
    L += [
        "## Tearing: max extent of the base model without CBF (m), all cases",
        "",
        "Mean [min, max] over trials of max_t max(l_x, l_y); initial extent: the value at omega = 10. "
        "'> 32 m': runs whose extent exceeded lambda = 32 m, i.e. with pieces beyond x = +-lambda/2 where "
        "grad c of eq. (19) changes sign (disintegrated).",
        "",
        "| omega (rad/s) | "
        + " | ".join(f"Case {c}" for c in case_rows)
        + " | "
        + " | ".join(f"Case {c} > 32 m" for c in case_rows)
        + " |",
        "|---" * (1 + 2 * len(case_rows)) + "|",
    ]
    ext = {c: r[r["controller"] == "none"].groupby("omega")["max_extent"] for c, r in case_rows.items()}
    for w in sorted(case_rows[CASES[0]]["omega"].unique()):
        cells = []
        for c in case_rows:
            e = ext[c].get_group(w)
            cells.append(f"{e.mean():.2f} [{e.min():.2f}, {e.max():.2f}]")
        counts = [f"{int((ext[c].get_group(w) > DISINTEGRATED_EXTENT).sum())} / {len(ext[c].get_group(w))}" for c in case_rows]
        L.append(f"| {w:.3f} | " + " | ".join(cells) + " | " + " | ".join(counts) + " |")
    L += [
        "",
        "## Case 1 at T_f = 8 s: minimum distance over the run (m), all trials",
        "",
        "| controller | mean | std | min over trials | max over trials | trials below r_s = 0.8 |",
        "|---|---|---|---|---|---|",
    ]
    for name in ctrl_order(t8["controller"]):
        d = t8[t8["controller"] == name]["min_distance"]
        L.append(
            f"| {name} | {d.mean():.6f} | {d.std():.6f} | {d.min():.6f} | {d.max():.6f} | {int((d < 0.8).sum())} / {len(d)} |"
        )
    L += [
        "",
        "Trial 0 time series (Fig. 3 data): minimum over t, and over t >= 5 s:",
        "",
        "| controller | min_t d(t) | min over t >= 5 s | time of the minimum (s) |",
        "|---|---|---|---|",
    ]
    df = ts[8.0]
    for name in ctrl_order(df["controller"]):
        g = df[df["controller"] == name]
        k = g["min_distance"].idxmin()
        L.append(f"| {name} | {g['min_distance'].min():.6f} | {g[g['t'] >= 5]['min_distance'].min():.6f} | {g.loc[k, 't']:.2f} |")
    L += [
        "",
        "Trial 0 time series (Fig. 4 data): rho(t) statistics (initial rho(0), then over the last 10 s):",
        "",
        "| T_f | controller | rho(0) | mean rho | min rho | max rho | max - min |",
        "|---|---|---|---|---|---|---|",
    ]
    for period in (0.5, 2.0):
        df = ts[period]
        for name in ctrl_order(df["controller"]):
            g = df[df["controller"] == name]
            last = g[g["t"] >= g["t"].max() - 10]["rho"]
            L.append(
                f"| {period:g} | {name} | {g['rho'].iloc[0]:.4f} | {last.mean():.4f} | {last.min():.4f} | "
                f"{last.max():.4f} | {last.max() - last.min():.4f} |"
            )
    base = select(case_rows[1], paper_controllers(ALT_GAMMAS).keys(), alt_omegas, alt_trials)
    L += [
        "",
        "## Alternative readings (Case 1, controllers none / gamma=0.5 / gamma=5)",
        "",
        "### base model on the same design (rows taken from the Case 1 sweep)",
        "",
        mean_std_table(base, "rho_Tf"),
        "none: " + shape_summary(base, "rho_Tf"),
        "",
        ratio_table(base, "rho_Tf")[0],
    ]
    for name, rows in alt_rows.items():
        L += [
            f"### {name}: {ALTERNATIVES[name]}",
            "",
            "rho_Tf:",
            "",
            mean_std_table(rows, "rho_Tf", 5),
            "none: " + shape_summary(rows, "rho_Tf"),
            "",
            "lock-in gain:",
            "",
            mean_std_table(rows, "gain", 5),
            "none (gain): " + shape_summary(rows, "gain"),
            "",
            ratio_table(rows, "rho_Tf")[0],
            "max extent (m):",
            "",
            mean_std_table(rows, "max_extent", 2),
            "min distance (m):",
            "",
            mean_std_table(rows, "min_distance"),
        ]
    L += overview_table(base, alt_rows, window)
    L += ["### observation window (recorded rho(t), base model)", ""]
    for col, label in (
        ("rho_Tf_first", "first period [0, T_f]"),
        ("rho_Tf_second", "second period [T_f, 2 T_f]"),
        ("rho_Tf_last", "last period (the package's default)"),
    ):
        L += [
            f"rho_Tf over the {label}:",
            "",
            mean_std_table(window, col),
            "none: " + shape_summary(window, col),
            "",
            ratio_table(window, col)[0],
        ]
    chk = window.merge(case_rows[1], on=["controller", "omega", "trial"], suffixes=("", "_sweep"))
    if len(chk):
        diff = float(np.max(np.abs(chk["rho_Tf_last"] - chk["rho_Tf"])))
        L += [
            f"Consistency: the last-period window recomputed here matches the Case 1 sweep's rho_Tf on "
            f"{len(chk)} runs to within {diff:.2e}.",
            "",
        ]
    history = path.parent / "timings.json"
    hist = json.loads(history.read_text()) if history.exists() else timings
    L += [
        "## Wall times (s) of every invocation (resumed runs skip finished work)",
        "",
        "```",
        json.dumps(hist, indent=1),
        "```",
        "",
    ]
    path.write_text("\n".join(L))


def code_state() -> dict:
    """The package's git commit and whether swarm_env/ had uncommitted changes (numbers depend on it)."""
    import subprocess

    import swarm_env

    def git(*a: str) -> str:
        try:
            return subprocess.run(["git", *a], cwd=DOCS.parent, capture_output=True, text=True, timeout=20).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return "?"

    dirty = git("status", "--porcelain", "--", "swarm_env")
    return {
        "swarm_env_version": swarm_env.__version__,
        "git_commit": git("rev-parse", "HEAD"),
        "swarm_env_uncommitted": dirty.splitlines() if dirty else [],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--trials",
        type=int,
        default=None,
        help="trials per (controller, omega) in the case sweeps (default 20, as in the paper; --quick: 1)",
    )
    p.add_argument("--alt-trials", type=int, default=None, help="trials for the alternative readings (default 10; --quick: 1)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--quick", action="store_true", help="smoke test into docs/quick/: 5 omegas, 1 trial")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bars")
    args = p.parse_args(argv)
    args.trials = args.trials if args.trials is not None else (1 if args.quick else 20)
    alt_trials = args.alt_trials if args.alt_trials is not None else (1 if args.quick else 10)
    if args.trials < 1 or alt_trials < 1:
        p.error("--trials and --alt-trials must be >= 1")
    alt_trials = min(alt_trials, args.trials)  # the base rows of the comparison come from the case sweeps
    omegas = list(DEFAULT_OMEGAS)
    if args.quick:
        omegas = [omegas[0], omegas[4], omegas[7], omegas[10], omegas[14]]
    alt_omegas = omegas if not args.quick else omegas[::2]
    root = DOCS / ("quick" if args.quick else "") / "results"
    figs = DOCS / ("quick" if args.quick else "") / "figures"
    root.mkdir(parents=True, exist_ok=True)
    figs.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    timings: dict = {"trials": args.trials, "alt_trials": alt_trials, **code_state()}
    t_all = time.perf_counter()
    log(f"gammas: none + {PAPER_GAMMAS}; omegas: {omegas}; trials {args.trials}; output {root}")

    case_rows = run_case_sweeps(root, figs, omegas, args.trials, args.seed, progress, timings)
    t8 = run_T8_sweep(root, args.trials, args.seed, progress, timings)
    ts = run_timeseries(root, figs, args.seed, timings)
    alt_rows = run_alternatives(root, alt_omegas, alt_trials, args.seed, progress, timings)
    window = run_window_alternative(root, alt_omegas, alt_trials, args.seed, timings)
    plot_tearing(case_rows, figs)
    base = select(case_rows[1], paper_controllers(ALT_GAMMAS).keys(), alt_omegas, alt_trials)
    plot_alternatives(base, alt_rows, window, figs)
    timings["total_s"] = round(time.perf_counter() - t_all, 1)
    old = root / "timings.json"
    prev = json.loads(old.read_text()) if old.exists() else []
    prev = prev if isinstance(prev, list) else [prev]
    prev.append({"finished": time.strftime("%Y-%m-%d %H:%M:%S"), "argv": sys.argv[1:], **timings})
    old.write_text(json.dumps(prev, indent=1))
    write_summary(root / "summary.md", args, case_rows, t8, ts, alt_rows, window, alt_omegas, alt_trials, timings)
    log(f"all done in {timings['total_s']} s; summary -> {root / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
