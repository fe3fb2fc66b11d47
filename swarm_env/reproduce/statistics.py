"""The report's numbers, computed from a sweep's rows with the criteria the report prints.

Every mean and ratio is made of :attr:`SweepResult.counted_rows
<swarm_env.evaluation.SweepResult.counted_rows>` (the package's one torn-trial rule: fragmented runs
left out, and a cell where most trials tore left out whole), and every gamma comes from the rows'
``gamma`` column (:attr:`~swarm_env.evaluation.SweepResult.gammas`).

>>> import pandas as pd
>>> rows = pd.DataFrame({"controller": ["none", "gamma=5"] * 2, "gamma": [None, 5.0] * 2,
...                      "omega": [0.1, 0.1, 1.0, 1.0], "trial": 0, "rho_Tf": [1.0, 0.8, 0.5, 0.5],
...                      "fragmented": False})
>>> ratios(SweepResult(rows))["gamma=5"].tolist()
[0.8, 1.0]
>>> threshold(SweepResult(rows))  # deviation exp(mean |ln ratio|) = 1.118 > 1 / SAME
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from swarm_env.evaluation.results import SweepResult

__all__ = [
    "KEEP_TOL",
    "SAME",
    "crossing",
    "deviation",
    "kept",
    "means",
    "named",
    "ratios",
    "shape",
    "threshold",
    "threshold_spread",
]

#: A ratio rho_Tf(gamma) / rho_Tf(none) at or above this counts as "the same response as no CBF".
SAME = 0.9
#: A run "keeps r_s" when its minimum distance is at least r_s minus this (the QP's round-off is ~1e-9 m).
KEEP_TOL = 1e-5


def named(res: SweepResult, gamma: float | None) -> str | None:
    """The name of ``res``'s (first) controller with this gamma (None: no CBF), or None if it has none."""
    gammas = res.gammas
    return next((c for c in res.controllers if gammas[c] == gamma), None)


def means(res: SweepResult, col: str = "rho_Tf") -> pd.DataFrame:
    """Mean over the trials that count: omega down, controllers across (no CBF first, then by gamma).

    A cell where fewer than half of the trials stayed connected is NaN ("torn"): the mean of the few
    survivors would compare another population of runs. The table spans every omega and controller
    with a connected run.
    """
    table = res.counted_rows.pivot_table(index="omega", columns="controller", values=col, aggfunc="mean")
    valid = res.valid_rows
    present = set(valid["controller"])
    return table.reindex(
        index=pd.Index(np.sort(valid["omega"].unique()), name="omega"),
        columns=pd.Index([c for c in res.controllers if c in present], name="controller"),
    )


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
    dev, gammas = deviation(res), res.gammas
    return _smallest_matching({gammas[c]: d for c, d in zip(dev.index, dev.to_numpy())}, level)


def _smallest_matching(dev: dict[Any, float], level: float) -> float | None:
    """From the largest gamma down, the last one before the first whose deviation exceeds 1/level."""
    out = None
    for gamma in sorted(dev, reverse=True):
        if not dev[gamma] <= 1.0 / level:
            break
        out = gamma
    return out


def _trial_cube(res: SweepResult) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The controllers (in :attr:`~swarm_env.evaluation.SweepResult.controllers` order) and two
    (omega, controller, trial) arrays: rho_Tf (NaN for a fragmented run or a missing one) and
    whether the run exists."""
    rows = res.rows
    omegas = np.sort(rows["omega"].unique())
    names = res.controllers
    trials = np.sort(rows["trial"].unique())
    values = np.full((len(omegas), len(names), len(trials)), np.nan)
    wi = np.searchsorted(omegas, rows["omega"].to_numpy())
    ci = np.array([names.index(c) for c in rows["controller"]])
    ti = np.searchsorted(trials, rows["trial"].to_numpy())
    values[wi, ci, ti] = np.where(res.fragmented.to_numpy(), np.nan, rows["rho_Tf"].to_numpy(dtype=float))
    present = np.zeros(values.shape, dtype=bool)
    present[wi, ci, ti] = True
    return names, values, present


def threshold_spread(res: SweepResult, draws: int = 200, seed: int = 0, level: float = SAME) -> dict[str, float]:
    """How stable :func:`threshold` is: its value over ``draws`` bootstrap resamples of the trials
    (trial k is the same start for every controller and omega, so trials are resampled jointly),
    as {threshold: share of the resamples}; "none" where no gamma qualifies. Deterministic (``seed``)."""
    names, values, present = _trial_cube(res)
    gammas = [res.gammas[c] for c in names[1:]]
    n_trials = values.shape[-1]
    rng = np.random.default_rng(seed)
    counts: dict[str, int] = {}
    for _ in range(draws):
        pick = rng.integers(0, n_trials, n_trials)
        v, p = values[..., pick], present[..., pick]
        ok = np.isfinite(v)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.where(ok, v, 0.0).sum(-1) / ok.sum(-1)
            m[~SweepResult.counts(ok.sum(-1), p.sum(-1))] = np.nan  # the torn-cell rule of means()
            dev = np.exp(np.nanmean(np.abs(np.log(m[:, 1:] / m[:, :1])), axis=0))
        th = _smallest_matching(dict(zip(gammas, dev)), level)
        key = "none" if th is None else f"{th:g}"
        counts[key] = counts.get(key, 0) + 1
    return {k: v / draws for k, v in sorted(counts.items(), key=lambda kv: -kv[1])}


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
    return out.loc[res.controllers]
