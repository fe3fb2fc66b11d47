"""Frequency-response results in the style of python-control: per-controller curves that plot together."""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from swarm_env.evaluation.plots import TORN_NOTE, mark_torn, torn_label

__all__ = ["COLUMNS", "MIN_CONNECTED_SHARE", "FrequencyResponse", "SweepResult"]

#: Columns of results.csv, one row per (controller, omega, trial).
COLUMNS = [
    "controller",
    "gamma",
    "condition",
    "omega",
    "period",
    "trial",
    "rho_Tf",
    "gain",
    "phase",
    "min_distance",
    "max_extent",
    "fallback_fraction",
    "fragmented",
]

#: A (controller, omega) cell's mean counts when at least this share of its trials stayed connected:
#: the mean of a few survivors of a torn population would describe another population of runs.
MIN_CONNECTED_SHARE = 0.5


def controller_style(name: str, gamma: float | None, condition: str | None = None) -> dict[str, Any]:
    """One look for a controller across all plots: no CBF black dashed on top; CBF coloured by
    log10(gamma) on a fixed scale [0.1, 100] (the same gamma has the same colour in every figure),
    solid for the paper's condition, dash-dotted with markers for the sampled-data condition."""
    import matplotlib.pyplot as plt

    if gamma is None:
        return {"color": "black", "linestyle": "--", "zorder": 5, "linewidth": 1.6}
    frac = (np.log10(np.clip(gamma, 0.1, 100.0)) + 1.0) / 3.0
    style = {"color": plt.get_cmap("plasma")(0.05 + 0.85 * frac), "linestyle": "-", "zorder": 3, "linewidth": 1.2}
    if condition == "sampled":
        style.update(linestyle="-.", marker="s", markersize=3, markerfacecolor="none")
    return style


def series_style(i: int) -> dict[str, Any]:
    """Matplotlib keywords of a figure's ``i``-th line: the ten default colours, then again with a
    dashed line and square markers, then dotted with triangles, so no two of 30 lines look alike."""
    colours = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9")
    lines, markers = ("-", "--", ":"), ("o", "s", "^")
    k = (i // len(colours)) % len(lines)
    return {"color": colours[i % len(colours)], "linestyle": lines[k], "marker": markers[k]}


def finish_figure(fig: Any, path: str | Path | None, title: str | None = None) -> Any:
    """Title and lay out ``fig``; save it as a PNG (and close it) when ``path`` is given."""
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def _circular_mean_deg(phases: pd.Series) -> float:
    """Mean of angles in degrees on the circle (+179 and -179 average to 180, not 0)."""
    z = np.exp(1j * np.radians(phases.to_numpy(dtype=float)))
    return float(np.degrees(np.angle(z.mean())))


@dataclass
class FrequencyResponse:
    """One controller's frequency response of the aspect ratio (mean and spread over trials).

    Attributes: ``name``, ``gamma``, ``omega`` (rad/s); ``rho_Tf`` (eq. 20, mean over trials),
    ``rho_Tf_std``, ``rho_Tf_lo``/``rho_Tf_hi`` (16th/84th percentiles over trials, the band drawn
    by :meth:`plot`); ``gain`` and ``phase`` (lock-in first harmonic of rho, phase in degrees, mean
    on the circle); ``min_distance`` (the run's minimum, mean over trials) and ``min_distance_min``
    (the worst trial); ``trials`` (per omega). Unpacks as ``omega, rho_Tf = response``.
    """

    name: str
    gamma: float | None
    omega: np.ndarray
    rho_Tf: np.ndarray
    rho_Tf_std: np.ndarray
    gain: np.ndarray
    phase: np.ndarray
    min_distance: np.ndarray
    trials: np.ndarray
    rho_Tf_lo: np.ndarray | None = None
    rho_Tf_hi: np.ndarray | None = None
    min_distance_min: np.ndarray | None = None
    condition: str | None = None

    def __iter__(self):
        return iter((self.omega, self.rho_Tf))

    def to_pandas(self) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "omega": self.omega,
                "rho_Tf": self.rho_Tf,
                "rho_Tf_std": self.rho_Tf_std,
                "gain": self.gain,
                "phase": self.phase,
                "min_distance": self.min_distance,
                "min_distance_min": self.min_distance_min,
                "rho_Tf_lo": self.rho_Tf_lo,
                "rho_Tf_hi": self.rho_Tf_hi,
                "trials": self.trials,
            }
        ).assign(controller=self.name, gamma=self.gamma)

    def to_csv(self, path: str | Path) -> None:
        self.to_pandas().to_csv(path, index=False)

    def to_json(self, path: str | Path) -> None:
        Path(path).write_text(self.to_pandas().to_json(orient="records", indent=1))

    def plot(self, ax: Any = None, quantity: str = "rho_Tf", **kwargs: Any) -> Any:
        """Plot on a log-omega axis (like the paper's Figs. 5-7).

        rho_Tf gets a band between the 16th and 84th percentiles over trials (positive, so it also
        works on log axes); "min_distance" plots the worst trial (a violation must not be averaged away).
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6, 4))
        if quantity == "min_distance" and self.min_distance_min is not None:
            y = self.min_distance_min
        else:
            y = getattr(self, quantity)
        (line,) = ax.semilogx(self.omega, y, **{"marker": "o", "markersize": 3, "label": self.name, **kwargs})
        if quantity == "rho_Tf" and self.rho_Tf_lo is not None:
            ax.fill_between(self.omega, self.rho_Tf_lo, self.rho_Tf_hi, color=line.get_color(), alpha=0.15)
        ax.set_xlabel("omega = 2 pi / T_f (rad/s)")
        ax.set_ylabel(
            {
                "rho_Tf": "rho_Tf (eq. 20)",
                "gain": "|rho| first harmonic",
                "phase": "phase (deg)",
                "min_distance": "min distance, worst trial (m)",
            }.get(quantity, quantity)
        )
        ax.grid(True, which="both", alpha=0.3)
        return ax


class SweepResult:
    """The result of :func:`~swarm_env.evaluation.frequency_sweep`.

    * ``.rows``: a DataFrame with :data:`COLUMNS`, one row per (controller, omega, trial);
    * ``.config``: the run's configuration (what ``run.json`` holds);
    * ``.responses`` (also iteration, and ``result["gamma=5"]``): one :class:`FrequencyResponse` per
      controller, no-CBF first, then by gamma;
    * ``.plot(path)``, ``.to_csv(path)``, ``.to_json(path)``, ``.to_pandas()``;
      ``SweepResult.read(folder)`` loads a finished (or interrupted) sweep from disk.
    """

    def __init__(self, rows: pd.DataFrame, config: dict[str, Any] | None = None) -> None:
        self.rows = rows.reset_index(drop=True)
        self.config = config or {}

    @property
    def valid_rows(self) -> pd.DataFrame:
        """The rows whose swarm stayed connected over the measurement window (``fragmented`` False)."""
        return self.rows[~self.fragmented]

    @property
    def fragmented(self) -> pd.Series:
        """Per row: did the run's swarm tear (the ``fragmented`` column, False when absent)."""
        if "fragmented" not in self.rows:
            return pd.Series(False, index=self.rows.index)
        return self.rows["fragmented"].astype(str).str.lower().isin(["true", "1", "1.0"])

    @property
    def connected_share(self) -> pd.DataFrame:
        """Fraction of each (omega, controller)'s trials that stayed connected: omega down, controllers across."""
        rows = self.rows.assign(_ok=~self.fragmented)
        return rows.pivot_table(index="omega", columns="controller", values="_ok", aggfunc="mean").sort_index()

    @property
    def fragmented_by_controller(self) -> dict[str, int]:
        """How many of each controller's runs fragmented (controllers with none left out)."""
        counts = self.rows.assign(_torn=self.fragmented).groupby("controller", sort=False)["_torn"].sum()
        return {str(c): int(n) for c, n in counts.items() if n}

    @property
    def cell_counts(self) -> pd.DataFrame:
        """Per (omega, controller) cell that has rows: its ``runs``, how many of them ``torn`` (fragmented),
        and whether it ``counted`` (:meth:`counts`); a cell not run yet has no entry (it is not torn)."""
        g = self.rows.assign(_torn=self.fragmented).groupby(["omega", "controller"])["_torn"].agg(["size", "sum"])
        cells = pd.DataFrame({"runs": g["size"].astype(int), "torn": g["sum"].astype(int)})
        return cells.assign(counted=self.counts(cells["runs"] - cells["torn"], cells["runs"]))

    @property
    def torn_cells(self) -> dict[str, list[float]]:
        """Per controller with a torn cell (one that does not count: left out of its response), those
        cells' omegas; in :attr:`controllers` order, controllers without one left out."""
        cells = self.cell_counts
        torn = cells[~cells["counted"].to_numpy(bool)].reset_index()
        by = {str(c): sorted(float(w) for w in g["omega"]) for c, g in torn.groupby("controller")}
        return {name: by[name] for name in self.controllers if name in by}

    def label(self, name: str) -> str:
        """``name`` for a legend: "NAME (torn: k/n runs)" when some of its frequencies are torn (its curve
        leaves them out, or it has none), else the name alone."""
        if name not in self.torn_cells:
            return name
        mine = (self.rows["controller"] == name).to_numpy()
        return torn_label(name, int(self.fragmented.to_numpy()[mine].sum()), int(mine.sum()))

    def fragmented_warning(self) -> str:
        """What ``swarm-env sweep`` warns about the torn runs, naming each controller with its counts
        (runs torn of its runs, and the frequencies where most of its trials tore); "" when none tore."""
        if not self.n_fragmented:
            return ""
        runs = self.rows.groupby("controller").size()
        n_omegas = self.rows.groupby("controller")["omega"].nunique()
        frag, torn_at = self.fragmented_by_controller, self.torn_cells
        who = []
        for name in (c for c in self.controllers if c in frag):
            text = f"{name}: {frag[name]} of {runs[name]} runs"
            k = len(torn_at.get(name, []))
            if k == n_omegas[name]:
                text += ", torn at every frequency (no curve)"
            elif k:
                text += f", torn at {k} of {n_omegas[name]} frequencies"
            who.append(text)
        return (
            f"{self.n_fragmented} of {len(self.rows)} runs fragmented ({'; '.join(who)}): their swarm was torn, some "
            "robots never came within r_v of the rest during the measurement window; they are left out of the means, "
            "and where most of a controller's trials tore, summary.md reads 'torn (k/n)' and the plot marks an x"
        )

    @property
    def n_fragmented(self) -> int:
        """How many rows measured a fragmented swarm (left out of :attr:`responses`, plots and summaries)."""
        return len(self.rows) - len(self.valid_rows)

    @staticmethod
    def counts(connected: Any, trials: Any) -> Any:
        """The torn-trial rule on counts (scalars or arrays): does a cell whose ``trials`` runs include
        ``connected`` connected ones count (at least :data:`MIN_CONNECTED_SHARE` of them)?"""
        return np.asarray(connected) >= MIN_CONNECTED_SHARE * np.asarray(trials)

    @property
    def counted_cells(self) -> pd.DataFrame:
        """omega down, controllers across: True where the cell counts (:meth:`counts`), False where it is torn."""
        grouped = self.rows.assign(_ok=~self.fragmented).pivot_table(
            index="omega", columns="controller", values="_ok", aggfunc=["sum", "count"]
        )
        ok = self.counts(grouped["sum"].to_numpy(float), grouped["count"].to_numpy(float))
        return pd.DataFrame(ok, index=grouped["sum"].index, columns=grouped["sum"].columns).sort_index()

    @property
    def counted_rows(self) -> pd.DataFrame:
        """The rows every mean, response and ratio is made of: the connected runs (:attr:`valid_rows`) of
        the cells that count (:attr:`counted_cells`); a cell where most trials tore is left out whole."""
        valid = self.valid_rows
        cells = pd.MultiIndex.from_arrays([valid["omega"], valid["controller"]])
        return valid[self.counted_cells.stack().reindex(cells).to_numpy(bool)]

    @property
    def gammas(self) -> dict[str, float | None]:
        """Each controller's gamma, from the rows' ``gamma`` column (None: no CBF)."""
        first = self.rows.drop_duplicates("controller")
        return {str(c): None if pd.isna(g) else float(g) for c, g in zip(first["controller"], first["gamma"])}

    @property
    def controllers(self) -> list[str]:
        """The controllers' names, no CBF first, then by gamma (then condition and name)."""
        first = self.rows.drop_duplicates("controller")
        cond = first["condition"] if "condition" in first else pd.Series(None, index=first.index)
        keys = {
            str(c): (-1.0 if pd.isna(g) else float(g), "" if pd.isna(k) else str(k), str(c))
            for c, g, k in zip(first["controller"], first["gamma"], cond)
        }
        return sorted(keys, key=keys.__getitem__)

    @property
    def responses(self) -> list[FrequencyResponse]:
        """One response per controller, from the rows that count (:attr:`counted_rows`; see
        :attr:`n_fragmented`): a frequency where most of a controller's trials tore is left out of its
        response, not averaged over the survivors.
        """
        out = []
        for name, df in self.counted_rows.groupby("controller", sort=False):
            g = (
                df.groupby("omega")
                .agg(
                    rho_Tf=("rho_Tf", "mean"),
                    rho_Tf_std=("rho_Tf", "std"),
                    gain=("gain", "mean"),
                    phase=("phase", _circular_mean_deg),
                    min_distance=("min_distance", "mean"),
                    min_distance_min=("min_distance", "min"),
                    rho_Tf_lo=("rho_Tf", lambda x: float(np.percentile(x, 16))),
                    rho_Tf_hi=("rho_Tf", lambda x: float(np.percentile(x, 84))),
                    trials=("trial", "count"),
                )
                .sort_index()
            )
            gamma = df["gamma"].iloc[0]
            cond = df["condition"].iloc[0] if "condition" in df else None
            out.append(
                FrequencyResponse(
                    str(name),
                    None if pd.isna(gamma) else float(gamma),
                    g.index.to_numpy(),
                    g["rho_Tf"].to_numpy(),
                    np.nan_to_num(g["rho_Tf_std"].to_numpy()),
                    g["gain"].to_numpy(),
                    g["phase"].to_numpy(),
                    g["min_distance"].to_numpy(),
                    g["trials"].to_numpy(),
                    g["rho_Tf_lo"].to_numpy(),
                    g["rho_Tf_hi"].to_numpy(),
                    g["min_distance_min"].to_numpy(),
                    None if pd.isna(cond) else str(cond),
                )
            )
        return sorted(out, key=lambda r: (-1.0 if r.gamma is None else r.gamma, r.condition or ""))

    def __getitem__(self, name: str) -> FrequencyResponse:
        for r in self.responses:
            if r.name == name:
                return r
        if name in self.controllers:  # every one of its frequencies is torn
            raise KeyError(f"controller {name!r} has no response: {self.label(name)}, torn at every frequency")
        raise KeyError(f"no controller {name!r}; have {self.controllers}")

    def __iter__(self) -> Iterable[FrequencyResponse]:
        return iter(self.responses)

    def to_pandas(self) -> pd.DataFrame:
        return self.rows.copy()

    def summary_markdown(self) -> str:
        """Markdown tables from the rows: mean rho_Tf per omega and controller (with the trial count),
        and per controller the worst minimum distance and the mean infeasible-QP fraction."""
        names = self.controllers  # every controller, also one whose every run tore ("torn (k/n)" throughout)
        table = self.valid_rows.pivot_table(index="omega", columns="controller", values="rho_Tf", aggfunc="mean")
        table = table.reindex(index=self.connected_share.index, columns=names)
        trials = int(self.rows.groupby(["controller", "omega"]).size().min())
        lines = [f"mean rho_Tf (eq. 20) over {trials} trials, per omega (rad/s) and controller:", ""]
        if self.n_fragmented:
            runs = "run" if self.n_fragmented == 1 else "runs"
            total = self.rows.groupby("controller").size()
            frag = self.fragmented_by_controller
            who = ", ".join(f"{c} {frag[c]}/{total[c]}" for c in names if c in frag)
            lines[0] = (
                lines[0][:-1] + f" (leaving out {self.n_fragmented} {runs} whose swarm fragmented: {who}; 'torn (k/n)': "
                "k of the n trials tore, fewer than half stayed connected):"
            )
        lines.append("| omega | " + " | ".join(names) + " |")
        lines.append("|---|" + "---|" * len(names))
        cells = self.cell_counts
        for omega, row in table.iterrows():
            lines.append(f"| {omega:.4g} | " + " | ".join(self._cell(cells, omega, c, v) for c, v in row.items()) + " |")
        lines += [
            "",
            "Per controller: the CBF condition (`paper`: eq. 12 as written, which can let a pair below r_s; `sampled`: "
            "exact under the zero-order hold, from a safe start), the worst minimum distance over all its runs, and "
            "the fallback fraction (share of its QPs that were infeasible and solved through the relaxation):",
            "",
            "| controller | condition | worst min distance (m) | mean fallback fraction |",
            "|---|---|---|---|",
        ]
        for name in names:
            g = self.rows[self.rows["controller"] == name]
            cond = g["condition"].iloc[0] if "condition" in g and not pd.isna(g["condition"].iloc[0]) else "no filter"
            lines.append(f"| {name} | {cond} | {g['min_distance'].min():.6f} | {g['fallback_fraction'].mean():.2e} |")
        return "\n".join(lines) + "\n"

    @staticmethod
    def _cell(cells: pd.DataFrame, omega: float, name: str, value: float) -> str:
        """One cell of the summary's table: the mean, "torn (k/n)", or "not run" (an interrupted sweep)."""
        if (omega, name) not in cells.index:
            return "not run"
        cell = cells.loc[(omega, name)]
        return f"{value:.4g}" if cell["counted"] else f"torn ({cell['torn']}/{cell['runs']})"

    def to_csv(self, path: str | Path) -> None:
        self.rows.to_csv(path, index=False)

    def to_json(self, path: str | Path) -> None:
        rows = json.loads(self.rows.to_json(orient="records"))  # NaN (no-CBF gamma) -> null: valid JSON
        Path(path).write_text(json.dumps({"config": self.config, "rows": rows}, indent=1, default=str, allow_nan=False))

    def plot(
        self,
        path: str | Path | None = None,
        quantities: tuple[str, ...] = ("rho_Tf", "gain", "min_distance"),
        title: str | None = None,
        logy: bool = True,
    ) -> Any:
        """One panel per quantity, one curve per controller; saves a PNG when ``path`` is given.

        ``logy`` (default) draws rho_Tf and the gain on a log axis, Bode-style: the responses span
        two decades, and on a linear axis the high-frequency curves are indistinguishable.
        """
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(quantities), figsize=(5.2 * len(quantities), 4), squeeze=False)
        for i, (ax, q) in enumerate(zip(axes[0], quantities)):
            self.draw(ax, q, legend=i == 0)
        if logy:
            for ax, q in zip(axes[0], quantities):
                if q in ("rho_Tf", "gain"):
                    ax.set_yscale("log")
        if "min_distance" in quantities and "r_s" in self.config:
            ax_d = axes[0][quantities.index("min_distance")]
            ax_d.axhline(self.config["r_s"], color="black", linestyle=":", linewidth=1.2, label="r_s")
            ax_d.annotate(
                "r_s", (1.0, self.config["r_s"]), xycoords=("axes fraction", "data"), ha="right", va="bottom", fontsize=8
            )
        axes[0][0].legend(fontsize=7)
        if self.n_fragmented:
            shown = {r.name for r in self.responses}
            gone = [name for name in self.controllers if name not in shown]
            note = f"({self.n_fragmented} fragmented runs left out" + (f"; torn throughout: {', '.join(gone)}" if gone else "")
            title = (title + "\n" if title else "") + note + (f"; {TORN_NOTE})" if self.torn_cells else ")")
        return finish_figure(fig, path, title)

    def draw(self, ax: Any, quantity: str = "rho_Tf", legend: bool = True) -> None:
        """One panel: every controller's curve in its :func:`controller_style`, labelled :meth:`label`; its torn
        frequencies as x marks at the foot (:func:`~swarm_env.evaluation.plots.mark_torn`), which are all a
        controller torn throughout draws, under its label when ``legend`` (the panel holding the legend)."""
        resp = {r.name: r for r in self.responses}
        torn_at = self.torn_cells
        first = self.rows.drop_duplicates("controller").set_index("controller")
        for name in self.controllers:
            cond = first["condition"].get(name) if "condition" in first else None
            style = controller_style(name, self.gammas[name], None if pd.isna(cond) else str(cond))
            if name in resp:
                resp[name].plot(ax=ax, quantity=quantity, **style, label=self.label(name))
            if name in torn_at:
                slot = list(torn_at).index(name)  # markers of controllers torn at one omega stack up
                mark_torn(ax, torn_at[name], style, slot, label=self.label(name) if legend and name not in resp else None)

    @classmethod
    def read(cls, directory: str | Path) -> SweepResult:
        d = Path(directory)
        rows = pd.read_csv(d / "results.csv")
        cfg_path = d / "run.json"
        cfg = json.loads(cfg_path.read_text()) if cfg_path.exists() else {}
        return cls(rows, cfg.get("config", cfg))


def plot_together(results: Iterable[Any], path: str | Path | None = None, quantity: str = "rho_Tf") -> Any:
    """Plot several results on one figure, like python-control's lists of responses.

    ``results`` holds :class:`FrequencyResponse` objects (one curve each, one panel) and/or
    :class:`SweepResult` objects (all their curves, one panel per sweep).
    """
    import matplotlib.pyplot as plt

    results = list(results)
    singles = [r for r in results if isinstance(r, FrequencyResponse)]
    sweeps = [r for r in results if isinstance(r, SweepResult)]
    if len(singles) + len(sweeps) != len(results):
        raise TypeError("plot_together takes FrequencyResponse and SweepResult objects")
    panels: list[Any] = ([singles] if singles else []) + sweeps
    titles = ([""] if singles else []) + [str(s.config.get("case", "")) for s in sweeps]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4), squeeze=False)
    for ax, panel, title in zip(axes[0], panels, titles):
        if isinstance(panel, SweepResult):  # its styles, and its torn controllers kept (SweepResult.draw)
            panel.draw(ax, quantity)
        for r in panel if isinstance(panel, list) else []:
            r.plot(ax=ax, quantity=quantity)
        ax.set_title(f"case {title}" if title else "")
        ax.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
