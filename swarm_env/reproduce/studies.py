"""The report's parameter studies and alternative readings: one function per section, each filling
its template (``templates/*.md``) and adding its verdict (see :mod:`~swarm_env.reproduce.report`)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from swarm_env.reproduce.figures import plot_curves
from swarm_env.reproduce.markdown import Document, md_table, number, render
from swarm_env.reproduce.statistics import KEEP_TOL, SAME, crossing, deviation, kept, means, named, ratios, shape, threshold

__all__ = ["STUDIES", "alternatives_section", "control_period_section", "position_section", "study_section"]

#: The m and eta studies: title, the paper's claim, and (value, sweep) from small to large.
STUDIES: dict[str, tuple[str, str, list[tuple[float, str]]]] = {
    "m": (
        "Study: the mass m (Case 1, eta = 20)",
        "A smaller m raises the peak frequency and needs a larger lower limit of gamma (section 4)",
        [(0.5, "study_m0.5"), (1.0, "study_m1"), (2.0, "study_m2")],
    ),
    "eta": (
        "Study: the viscosity eta (Case 1, m = 1)",
        "A smaller eta raises the peak frequency and needs a larger lower limit of gamma (section 4)",
        [(5.0, "study_eta5"), (10.0, "study_eta10"), (20.0, "study_m1"), (40.0, "study_eta40")],
    ),
}
#: The T_c study's control periods (s), each a sweep ``study_Tc<T_c>``.
CONTROL_PERIODS = (0.01, 0.02, 0.04, 0.08)
#: The alternative readings of the model: (label, sweep); the first is the paper's literal reading.
READINGS = [
    ("paper's literal reading", "alt_base"),
    ("unforced (A = 1e-9, un-normalised)", "alt_unforced_A1e-9"),
    ("un-normalised gradient, A = 0.01", "alt_unnormalised_A0.01"),
    ("un-normalised gradient, A = lambda / 2 pi", "alt_unnormalised_A5.093"),
    ("4 x 5 grid", "alt_grid_4x5"),
    ("hexagonal layout", "alt_hexagonal"),
    ("window 1 period earlier", "alt_window1"),
    ("window 2 periods earlier", "alt_window2"),
]
UNFORCED = "alt_unforced_A1e-9"


def study_section(doc: Document, param: str) -> str:
    """The m or eta study: per value of the parameter, the no-CBF curve's shape, where it crosses
    0.1 (the stand-in for the paper's peak frequency) and the threshold gamma."""
    title, claim, variants = STUDIES[param]
    res = {v: doc.get(n) for v, n in variants}
    colors = ("tab:blue", "tab:green", "tab:orange", "tab:red", "tab:purple")
    figure = f"study_{param}.png"
    link = doc.figure(
        figure, lambda p: plot_curves([(f"{param} = {v:g}", r, c) for (v, r), c in zip(res.items(), colors)], p, title)
    )
    rows, crossings, thresholds = [], [], []
    for v, r in res.items():
        sh, c, th = shape(r), crossing(r), threshold(r)
        crossings.append(c)
        thresholds.append(math.inf if th is None else th)
        peak = ", ".join(f"{w:.3f}" for w in sh["peaks"]) or "none"
        rows.append([f"{v:g}", f"{sh['argmax']:.3f}", peak, number(c, 3), "-" if th is None else f"{th:g}"])
        rows[-1].append(number(deviation(r).get(named(r, 1.0), np.nan), 3))
    header = [param, "argmax omega (none)", "interior maxima", "omega where rho_Tf = 0.1 (rad/s)", "threshold gamma"]
    text = render(
        "study.md",
        title=title,
        data=doc.data(*(n for _, n in variants)),
        figure_name=figure,
        figure_link=link,
        param=param,
        table=md_table([*header, "deviation factor gamma=1"], rows),
        factor=f"{1 / SAME:.3g}",
    )
    # values are listed from small to large: the claim is that both fall as the parameter grows
    falls = all(a > b for a, b in itertools.pairwise(crossings))
    th_ok = all(a >= b for a, b in itertools.pairwise(thresholds)) and thresholds[0] > thresholds[-1]
    doc.verdict(
        claim,
        f"rho_Tf = 0.1 at {' / '.join(number(c, 3) for c in crossings)} rad/s and threshold gamma "
        f"{' / '.join('none' if t == math.inf else f'{t:g}' for t in thresholds)} "
        f"for {param} = {' / '.join(f'{v:g}' for v in res)}",
        f"the crossing frequency falls strictly as {param} grows (the response moves up as {param} shrinks), and the "
        "threshold gamma falls too (not rising, lower at the largest value)",
        True if falls and th_ok else (None if falls or th_ok else False),
    )
    return text


def _safe_limit(k: dict[str, bool], gammas: dict[str, float | None]) -> float | None:
    """The largest gamma below which every gamma keeps r_s (``k``: controller -> has runs below r_s)."""
    limit = None
    for c, below in k.items():
        if below:
            break
        limit = gammas[c]
    return limit


def control_period_section(doc: Document, r_s: float) -> str:
    """The T_c study: which gammas keep r_s at each control period, and the largest one that does."""
    rows, limits = [], []
    for tc in CONTROL_PERIODS:
        res = doc.get(f"study_Tc{tc:g}")
        k, gammas = kept(res, r_s), res.gammas
        cbf = [c for c in k.index if gammas[c] is not None]
        limit = _safe_limit({c: bool(k.below[c]) for c in cbf}, gammas)
        limits.append(limit)
        rows.append(
            [
                f"{tc:g}",
                f"{1 / tc:g}",
                "-" if limit is None else f"{limit:g}",
                ", ".join(f"{gammas[c]:g}" for c in cbf if not k.below[c]) or "none",
                *(f"{k.below[c]}/{k.runs[c]} ({k.worst[c]:.6f})" for c in cbf),
            ]
        )
    ref = doc.get("study_Tc0.02")
    cbf_names = [c for c in kept(ref, r_s).index if ref.gammas[c] is not None]
    header = ["T_c (s)", "1/T_c", "largest gamma keeping r_s", "every gamma keeping r_s"]
    text = render(
        "control_period.md",
        data=doc.data(*(f"study_Tc{tc:g}" for tc in CONTROL_PERIODS)),
        table=md_table([*header, *(f"{c}: below/runs (worst)" for c in cbf_names)], rows),
        tol=f"{KEEP_TOL:g}",
    )
    lims = [0.0 if x is None else x for x in limits]  # None: even the smallest gamma lets a run through
    smallest = f"< {ref.gammas[cbf_names[0]]:g}"
    doc.verdict(
        "A larger T_c lowers the upper limit of gamma (section 4)",
        f"largest gamma keeping r_s: {' / '.join(smallest if x is None else f'{x:g}' for x in limits)} "
        f"for T_c = {' / '.join(f'{t:g}' for t in CONTROL_PERIODS)} s",
        "the limit does not rise with T_c and is lower at T_c = 0.08 than at 0.01",
        all(a >= b for a, b in itertools.pairwise(lims)) and lims[-1] < lims[0],
    )
    return text


def position_section(doc: Document) -> str:
    """Where the swarm starts: the no-CBF response centred at x = 0 against x = 8 m."""
    base, x8 = doc.get("alt_base"), doc.get("position_x8")
    figure = "position_x8.png"
    link = doc.figure(figure, lambda p: plot_curves([("x = 0", base, "black"), ("x = 8", x8, "tab:red")], p, "swarm position"))
    m0, m8 = means(base)["none"], means(x8)["none"]
    ratio = (m8 / m0).dropna()
    text = render(
        "position.md",
        data=doc.data("alt_base", "position_x8"),
        figure_name=figure,
        figure_link=link,
        table=md_table(
            ["omega (rad/s)", "x = 0", "x = 8", "ratio"],
            [[f"{w:.3f}", number(m0[w]), number(m8[w]), number(ratio[w])] for w in ratio.index],
        ),
    )
    doc.verdict(
        "(unstated) Where the swarm starts: centred at x = 0",
        f"centring at x = 8 m scales the no-CBF rho_Tf by {number(ratio.min(), 2)} to {number(ratio.max(), 2)}",
        "not a claim of the paper: a key choice it leaves unstated",
        "reported",
    )
    return text


def alternatives_section(doc: Document) -> str:
    """The alternative readings of the model: does any bring back a forced peak near 1 rad/s?"""
    unforced = means(doc.get(UNFORCED))["none"]
    rows, any_peak = [], False
    for label, n in READINGS:
        r = doc.get(n)
        sh, m, q = shape(r), means(r)["none"], ratios(r).mean()
        near = [w for w in sh["peaks"] if 0.5 <= w <= 2.0]
        forced = bool(np.all(m.to_numpy() > 10 * unforced.reindex(m.index).to_numpy()))
        any_peak |= bool(near) and forced and n != UNFORCED
        peaks = ", ".join(f"{w:.3f}" for w in sh["peaks"]) or "none"
        rows.append([label, number(m.iloc[0]), number(m.iloc[-1]), f"{sh['argmax']:.3f}", peaks, "yes" if forced else "no"])
        rows[-1] += [number(q.get(named(r, 0.5), np.nan)), number(q.get(named(r, 5.0), np.nan))]
    header = ["reading", "none at the lowest connected omega", "none at 10 rad/s", "argmax", "interior maxima"]
    text = render(
        "alternatives.md",
        data=doc.data(*(n for _, n in READINGS)),
        table=md_table([*header, "> 10x unforced everywhere", "ratio gamma=0.5", "ratio gamma=5"], rows),
    )
    doc.verdict(
        "An alternative reading of the model brings the peak near 1 rad/s back",
        f"{len(READINGS) - 1} readings tried (table in the section on alternative readings)",
        "an interior maximum in [0.5, 2] rad/s of a curve > 10x the unforced control",
        any_peak,
    )
    return text
