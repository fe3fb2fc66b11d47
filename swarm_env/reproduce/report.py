"""The reproduction's report: one function per section, each filling its Markdown template
(``templates/*.md``) with the numbers of :mod:`~swarm_env.reproduce.statistics`, and adding its
verdicts to the table at the top.

The report reads only the files the sweeps write (``results.csv``, ``run.json``), the time-series
summary and ``timings.json``, so it can be regenerated, and checked, from those files alone.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from swarm_env.analysis import recommend_gamma
from swarm_env.config import SwarmConfig
from swarm_env.evaluation.results import SweepResult
from swarm_env.reproduce.figures import plot_extent, plot_timeseries
from swarm_env.reproduce.markdown import (
    Document,
    fragmented_note,
    md_table,
    mean_std_table,
    number,
    ratio_table,
    render,
    spread_text,
    threshold_text,
)
from swarm_env.reproduce.plan import SWEEPS, timeseries_controllers
from swarm_env.reproduce.statistics import (
    KEEP_TOL,
    SAME,
    deviation,
    kept,
    named,
    ratios,
    shape,
    threshold,
    threshold_spread,
)
from swarm_env.reproduce.studies import alternatives_section, control_period_section, position_section, study_section

__all__ = ["write_report"]

#: The frequency-response sweeps of the three cases (and Case 2 at the caption's eta), with their titles.
CASES = {
    "case1": "Case 1: 20 robots, 5 x 4 grid, eta = 20 (paper Figs. 3-5)",
    "case2": "Case 2: 36 robots, 9 x 4 grid, eta = 20 (the case list; paper Fig. 6)",
    "case3": "Case 3: 20 robots, 5 x 4 grid, eta = 5 (paper Fig. 7)",
    "case2_eta5": "Case 2 with eta = 5 (the caption of Fig. 6)",
}


def write_report(
    root: str | Path, path: str | Path | None = None, quick: bool = False, figures: bool = True, write: bool = True
) -> str:
    """Write the Markdown report (default ``root/report.md``) from the files in ``root``; returns its text.

    ``figures=False`` leaves the PNGs alone and ``write=False`` only returns the text: the text is a
    function of the CSVs alone, which is how a test checks a committed report against its data.
    """
    root = Path(root)
    path = Path(path) if path is not None else root / "report.md"
    doc = Document(root, path, quick, figures)
    r_s = SwarmConfig().r_s
    body = [case_section(doc, name, title, r_s) for name, title in CASES.items()]
    case_verdicts(doc)
    body += [
        min_distance_section(doc, r_s),
        aspect_ratio_section(doc),
        study_section(doc, "m"),
        study_section(doc, "eta"),
        control_period_section(doc, r_s),
        position_section(doc),
        tearing_section(doc),
        alternatives_section(doc),
        render("reading.md"),
        gamma_bound_section(doc),
    ]
    text = "\n".join([header(doc), *body]).rstrip() + "\n"
    if write:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return text


def header(doc: Document) -> str:
    """Title, protocol, provenance and wall time, and the table of every verdict of the sections."""
    timings_path = doc.root / "timings.json"
    timings = json.loads(timings_path.read_text()) if timings_path.exists() else {}
    used = {n: t for n, t in sorted(timings.items()) if n in SWEEPS or n == "timeseries"}
    config = doc.get("case1").config
    return render(
        "header.md",
        flags=" --quick" if doc.quick else "",
        quick_note=render("quick_note.md") if doc.quick else "",
        package=config.get("package", "swarm-env"),
        version=config.get("version", "?"),
        commit=(config.get("git_commit") or "unknown")[:12],
        wall_time=f"{sum(t['wall_time_s'] for t in used.values()):.0f}",
        timings=doc.link(timings_path),
        verdicts=md_table(["claim (paper)", "measured here", "criterion", "reproduces?"], doc.verdicts),
    )


def case_section(doc: Document, name: str, title: str, r_s: float) -> str:
    """One case's frequency response: rho_Tf per omega and controller, the ratios to no CBF, the
    threshold gamma (and its bootstrap spread), and the minimum distances."""
    res = doc.get(name)
    omegas, trials = SWEEPS[name].design(doc.quick)
    sh = shape(res)
    figure = f"{name}_frequency_response.png"
    return render(
        "case.md",
        title=title,
        data=doc.data(name),
        n_omegas=len(omegas),
        trials=trials,
        figure_name=figure,
        figure_link=doc.figure(figure, lambda p: res.plot(p, title=title)),
        mean_std="\n".join(mean_std_table(res)),
        fragmented=fragmented_note(res),
        argmax=f"{sh['argmax']:.3f}",
        falls=sh["falls"],
        steps=sh["steps"],
        maxima=f"interior local maxima at {', '.join(f'{w:.3f}' for w in sh['peaks'])} rad/s."
        if sh["peaks"]
        else "no interior maximum.",
        ratios="\n".join(ratio_table(res)),
        factor=f"{1 / SAME:.3g}",
        threshold=threshold_text(threshold(res)),
        spread=spread_text(threshold_spread(res)),
        r_s=r_s,
        tol=f"{KEEP_TOL:g}",
        kept=md_table(
            ["controller", "worst (m)", "runs below", "runs"],
            [[c, f"{k.worst:.6f}", int(k.below), int(k.runs)] for c, k in kept(res, r_s).iterrows()],
        ),
    )


def case_verdicts(doc: Document) -> None:
    """The verdicts on the cases' frequency responses: the peaks, the threshold gamma, eq. (18)."""
    c1, c2, c3, c2e = (doc.get(n) for n in CASES)
    _verdict_peak(doc, c1, (0.5, 2.0), "The no-CBF response peaks near 1 rad/s at eta = 20 (Figs. 5-6)", "Case 1")
    _verdict_peak(doc, c2, (0.5, 2.0), "... and in Case 2 (Fig. 6, eta = 20)", "Case 2")
    _verdict_peak(doc, c2e, (1.0, 4.0), "... or, with the caption's eta = 5, near 2 rad/s (Fig. 6)", "Case 2, eta = 5")
    _verdict_peak(doc, c3, (1.0, 4.0), "The no-CBF response peaks near 2 rad/s at eta = 5 (Fig. 7)", "Case 3")
    for res, case in ((c1, "Case 1"), (c2, "Case 2")):
        th, dev, gammas = threshold(res), deviation(res), res.gammas
        small_deviate = all(dev[c] > 1 / SAME for c in dev.index if (g := gammas[c]) is not None and g < 1)
        doc.verdict(
            f"gamma < 1 deviates from no CBF and gamma >= 1 does not ({case})",
            f"deviation factors {', '.join(f'{c}: {dev[c]:.2f}' for c in dev.index)}; threshold gamma {threshold_text(th)} "
            f"(bootstrap: {spread_text(threshold_spread(res))})",
            f"every gamma < 1 deviates by more than a factor {1 / SAME:.3g} and the threshold gamma is <= 1 "
            "(partly: only the first holds)",
            True if th is not None and th <= 1 and small_deviate else (None if small_deviate else False),
        )
    th1, th3 = threshold(c1), threshold(c3)
    doc.verdict(
        "With eta = 5 the threshold moves up: gamma < 2 deviates, larger gammas do not (Case 3)",
        f"threshold gamma {threshold_text(th1)} (Case 1) -> {threshold_text(th3)} (Case 3)",
        "yes: Case 3's threshold is larger than Case 1's; partly: it moves up but no gamma of the grid matches no CBF",
        (None if th3 is None else th3 > th1) if th1 is not None else False,
    )
    _verdict_lowpass(doc, c1)


def _verdict_peak(doc: Document, res: SweepResult, where: tuple[float, float], claim: str, case: str) -> None:
    sh = shape(res)
    peaks = [w for w in sh["peaks"] if where[0] <= w <= where[1]]
    doc.verdict(
        claim,
        f"{case}: largest at {sh['argmax']:.3f} rad/s, {sh['falls']} of {sh['steps']} steps fall"
        + (f", interior maxima at {', '.join(f'{w:.3f}' for w in sh['peaks'])}" if sh["peaks"] else ", no interior maximum"),
        f"an interior local maximum of the mean no-CBF rho_Tf in [{where[0]:g}, {where[1]:g}] rad/s",
        bool(peaks),
    )


def _verdict_lowpass(doc: Document, res: SweepResult) -> None:
    """Eq. (18): a low-pass with breakpoint gamma leaves omega < gamma unaffected and cuts omega > gamma."""
    r = ratios(res)
    parts, ok = [], []
    for gamma in (0.5, 1.0):
        col = r[named(res, gamma)].dropna()
        below, above = col[col.index < gamma].mean(), col[col.index > gamma].mean()
        parts.append(f"gamma = {gamma:g}: {number(below, 2)} below omega = gamma, {number(above, 2)} above")
        if np.isfinite(below) and np.isfinite(above):
            ok.append(bool(below >= SAME and above < below))
    doc.verdict(
        "The CBF acts as a low-pass with breakpoint gamma, eq. (18) (Case 1)",
        "mean ratio " + "; ".join(parts),
        f"ratio >= {SAME} below omega = gamma and lower above it (where both are measured)",
        None if not ok else (all(ok) if all(ok) or not any(ok) else None),
    )


def min_distance_section(doc: Document, r_s: float) -> str:
    """Fig. 3: the minimum distance at T_f = 8 s, with and without CBF, and whether the CBF keeps r_s
    over every case's whole sweep."""
    t8 = doc.get("case1_T8")
    k8, gammas = kept(t8, r_s), t8.gammas
    if doc.figures:
        (doc.root / "figures").mkdir(parents=True, exist_ok=True)
        plot_timeseries(doc.root, doc.root / "figures")
    by = t8.rows.groupby("controller")["min_distance"]
    mean, std, lo, hi = by.mean(), by.std(), by.min(), by.max()
    text = render(
        "min_distance.md",
        data=doc.data("case1_T8"),
        summary=doc.link(doc.root / "timeseries_summary.csv"),
        figure_link=doc.link(doc.root / "figures" / "fig3_min_distance_T8.png"),
        table=md_table(
            ["controller", "mean", "std", "min over trials", "max over trials", f"runs below r_s - {KEEP_TOL:g}"],
            [
                [
                    c,
                    f"{mean[c]:.6f}",
                    f"{np.nan_to_num(std[c]):.6f}",
                    f"{lo[c]:.6f}",
                    f"{hi[c]:.6f}",
                    f"{k8.below[c]} / {k8.runs[c]}",
                ]
                for c in k8.index
            ],
        ),
    )
    doc.verdict(
        "Without CBF the minimum distance falls below r_s = 0.8 at T_f = 8 s (Fig. 3)",
        f"mean {mean['none']:.4f}; below r_s in {k8.below['none']} of {k8.runs['none']} runs",
        "every no-CBF run goes below r_s",
        bool(k8.below["none"] == k8.runs["none"]),
    )
    safe = [c for c in k8.index if (g := gammas[c]) is not None and g <= 20]
    g100 = named(t8, 100.0)
    doc.verdict(
        "With CBF the distance stays >= r_s; gamma = 100 grazes it (Fig. 3)",
        f"gamma <= 20: {sum(k8.below[c] for c in safe)} runs below r_s - {KEEP_TOL:g}; gamma = 100: "
        f"{k8.below.get(g100, 0)} of {k8.runs.get(g100, 0)} below, worst {k8.worst.get(g100, np.nan):.6f}",
        f"no run with gamma <= 20 below r_s - {KEEP_TOL:g} m, and gamma = 100 below it",
        not [c for c in safe if k8.below[c]] and k8.below.get(g100, 0) > 0,
    )
    _verdict_keeps_r_s(doc, r_s)
    return text


def _verdict_keeps_r_s(doc: Document, r_s: float) -> None:
    below = {}
    for name, label in (("case1", "Case 1"), ("case2", "Case 2"), ("case3", "Case 3"), ("case2_eta5", "Case 2, eta = 5")):
        k = kept(doc.get(name), r_s)
        bad = [c for c in k.index if c != "none" and k.below[c]]
        below[label] = ", ".join(f"{c} ({k.below[c]}/{k.runs[c]}, worst {k.worst[c]:.4f})" for c in bad) or "none"
    doc.verdict(
        "The CBF keeps r_s in every case, over the whole frequency sweep",
        "; ".join(f"{label}: {text}" for label, text in below.items()) + f" (gammas with runs below r_s - {KEEP_TOL:g} m)",
        f"no run with a CBF below r_s - {KEEP_TOL:g} m, in any case and at any frequency",
        all(text == "none" for text in below.values()),
    )


def aspect_ratio_section(doc: Document) -> str:
    """Fig. 4: the aspect ratio of trial 0's time series under each gamma at T_f = 0.5 s and 2 s."""
    ts = pd.read_csv(doc.root / "timeseries_summary.csv")
    text = render(
        "aspect_ratio.md",
        figure_link=doc.link(doc.root / "figures" / "fig4_rho_T0.5_T2.png"),
        table=md_table(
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
    )
    t05 = ts[ts["period"] == 0.5].set_index("controller")["rho_mean_last10s"]
    drift = (t05 - t05["none"]).abs()
    gammas = {n: c.gamma for n, c in timeseries_controllers().items()}
    small = [c for c in drift.index if (g := gammas[c]) is not None and g < 1]
    large = [c for c in drift.index if (g := gammas[c]) is not None and g >= 1]
    small_differ = all(drift[c] > 0.05 for c in small)
    doc.verdict(
        "gamma < 1 does not keep the initial aspect ratio; gamma >= 1 does (Fig. 4, T_f = 0.5 s)",
        f"|mean rho - no-CBF mean rho| over the last 10 s: {', '.join(f'{c}: {drift[c]:.3f}' for c in small + large)}",
        "every gamma < 1 differs from no CBF by > 0.05 and every gamma >= 1 by < 0.01",
        True if small_differ and all(drift[c] < 0.01 for c in large) else (None if small_differ else False),
    )
    return text


def tearing_section(doc: Document) -> str:
    """The no-CBF swarm's largest extent and how many runs tore, per omega, in the three cases."""
    cases = {"Case 1": doc.get("case1"), "Case 2": doc.get("case2"), "Case 3": doc.get("case3")}
    ext = {k: r.rows[r.rows["controller"] == "none"].groupby("omega") for k, r in cases.items()}
    rows = []
    for w in sorted(cases["Case 1"].rows["omega"].unique()):
        cells = []
        for by_omega in ext.values():
            g = by_omega.get_group(w)
            cells.append(f"{g['max_extent'].median():.2f} ({int(SweepResult(g).fragmented.sum())}/{len(g)})")
        rows.append([f"{w:.3f}", *cells])
    figure = "tearing_max_extent.png"
    return render(
        "tearing.md",
        figure_name=figure,
        figure_link=doc.figure(figure, lambda p: plot_extent(cases, p)),
        table=md_table(["omega (rad/s)", "Case 1", "Case 2", "Case 3"], rows),
    )


def gamma_bound_section(doc: Document) -> str:
    """The model-based lower bound of gamma (:func:`~swarm_env.analysis.recommend_gamma`) against the
    threshold measured in each case."""
    rows = []
    for case_id, name in ((1, "case1"), (2, "case2"), (3, "case3")):
        rec = recommend_gamma(SwarmConfig.paper_case(case_id))
        th = threshold(doc.get(name))
        rows.append(
            [
                case_id,
                f"{rec.damping_ratio:.2f}",
                f"{rec.lower:.3g}",
                threshold_text(th),
                "-" if th is None else f"{th / rec.lower:.1f}x",
            ]
        )
    return render(
        "gamma_bound.md",
        table=md_table(
            ["case", "damping ratio", "recommended lower bound (rad/s)", "measured threshold gamma", "measured / bound"],
            rows,
        ),
    )
