"""Deformability metrics of section 3.4: rho_Tf (eq. 20) and a lock-in estimate of rho's first harmonic."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["analysis_window", "connected_components", "lockin", "rho_Tf", "run_duration"]


def run_duration(period: float, min_periods: float = 3.0, min_time: float = 30.0) -> float:
    """Simulated time for one run: at least ``min_periods`` forcing periods and ``min_time`` seconds."""
    if period <= 0:
        raise ValueError(f"period must be > 0, got {period!r}")
    return max(min_periods * period, min_time)


def analysis_window(t_end: float, period: float) -> tuple[float, float]:
    """The observation range of eq. (20), [T_o - T_f/2, T_o + T_f/2], with T_o = t_end - T_f/2.

    T_o is put one half period before the end of the run, so the window is the run's last full
    forcing period: every run lasts >= 3 periods and >= 30 s, so at least two periods (and 15 s)
    of transient precede the window.
    """
    return t_end - period, t_end


def rho_Tf(rho: ArrayLike, t: ArrayLike, period: float, T_o: float | None = None) -> float:
    """eq. (20): max - min of rho(t) over [T_o - T_f/2, T_o + T_f/2] (default T_o: see analysis_window)."""
    rho, t = np.asarray(rho, dtype=np.float64), np.asarray(t, dtype=np.float64)
    lo, hi = analysis_window(float(t[-1]), period) if T_o is None else (T_o - period / 2, T_o + period / 2)
    sel = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    if sel.sum() < 2:
        raise ValueError(f"the window [{lo}, {hi}] holds fewer than 2 samples of rho")
    return float(rho[sel].max() - rho[sel].min())


def lockin(rho: ArrayLike, t: ArrayLike, period: float, n_periods: int | None = None) -> tuple[float, float]:
    """First harmonic of rho at the forcing frequency: least-squares fit of c + a sin(wt) + b cos(wt).

    Fitted over the last ``n_periods`` whole forcing periods (default: as many whole periods as fit in
    the second half of the run, at least one). Returns ``(amplitude, phase_deg)``, the phase of rho's
    harmonic relative to the forcing term sin(2 pi t / T_f) of eq. (19), in degrees in (-180, 180].
    Being a projection on one frequency, it rejects noise and the square wave's higher harmonics.
    """
    rho, t = np.asarray(rho, dtype=np.float64), np.asarray(t, dtype=np.float64)
    w = 2 * np.pi / period
    t_end = float(t[-1])
    if n_periods is None:
        n_periods = max(1, int(np.floor(0.5 * (t_end - t[0]) / period)))
    sel = t >= t_end - n_periods * period - 1e-9
    tt, yy = t[sel], rho[sel]
    X = np.stack([np.ones_like(tt), np.sin(w * tt), np.cos(w * tt)], axis=1)
    coef, *_ = np.linalg.lstsq(X, yy, rcond=None)
    a, b = coef[1], coef[2]
    return float(np.hypot(a, b)), float(np.degrees(np.arctan2(b, a)))


def connected_components(dist: np.ndarray, r_v: float) -> np.ndarray:
    """Number of connected components of each swarm's neighbour graph (edges: ||x_ij|| <= r_v), (batch,).

    ``dist`` is the (batch, robots, robots) distance matrix (the diagonal may be inf). Vectorized
    label propagation: every robot takes the smallest label among itself and its neighbours until
    nothing changes (at most robots - 1 sweeps); checked against scipy's graph search in the tests.
    It works on the whole batch at once, where scipy's search needs a dense-to-sparse conversion per swarm.
    """
    return components(np.asarray(dist) <= r_v)


def components(adj: np.ndarray) -> np.ndarray:
    """Number of connected components of each swarm's graph from its (batch, robots, robots) boolean
    adjacency (symmetric; the diagonal is ignored), (batch,); see :func:`connected_components`."""
    adj = np.asarray(adj, dtype=bool)
    b, n, _ = adj.shape
    labels = np.broadcast_to(np.arange(n), (b, n)).copy()
    big = n
    for _ in range(n):
        cand = np.where(adj, labels[:, None, :], big).min(axis=-1)
        new = np.minimum(labels, cand)
        if np.array_equal(new, labels):
            break
        labels = new
    # each component's label is its smallest index, held by exactly one robot: count those
    return (labels == np.arange(n)).sum(axis=1)
