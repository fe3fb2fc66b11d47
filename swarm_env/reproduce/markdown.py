"""The report's Markdown: its prose templates (``templates/*.md``, package data, filled with
:class:`string.Template`), its tables and number formats, and :class:`Document`, the report being
written (the results it read, its figures and links, its verdicts).

>>> number(0.00012), number(2.5), number(float("nan"))
('1.20e-04', '2.5000', '-')
>>> print(md_table(["a", "b"], [[1, 2]]))
| a | b |
|---|---|
| 1 | 2 |
"""

from __future__ import annotations

import os
import string
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.evaluation.results import SweepResult
from swarm_env.reproduce.plan import SWEEPS
from swarm_env.reproduce.statistics import deviation, ratios

__all__ = ["Document", "md_table", "mean_std_table", "number", "ratio_table", "render"]


def render(name: str, **values: Any) -> str:
    """The template ``templates/<name>`` with its ``$placeholders`` filled (every one must be given)."""
    text = (resources.files("swarm_env.reproduce") / "templates" / name).read_text(encoding="utf-8")
    return string.Template(text).substitute(values)


def number(v: float, digits: int = 4) -> str:
    """``digits`` decimals, or 3 significant digits in e-notation for a value too small for them; "-" for NaN."""
    if not np.isfinite(v):
        return "-"
    return f"{v:.2e}" if 0 < abs(v) < 10 ** (-digits + 1) else f"{v:.{digits}f}"


def table_lines(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """A Markdown table, one line per row."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(map(str, r)) + " |" for r in rows)]


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table as one string."""
    return "\n".join(table_lines(header, rows))


def threshold_text(th: float | None) -> str:
    return "none of the gammas (even the largest deviates)" if th is None else f"{th:g}"


def spread_text(spread: dict[str, float]) -> str:
    return ", ".join(f"{k} in {100 * v:.0f} %" for k, v in spread.items())


def mean_std_table(res: SweepResult, col: str = "rho_Tf") -> list[str]:
    """omega down, controllers across: 'mean ± std' over the connected trials, or 'torn (k/n)' where
    k of the n trials fragmented and the cell does not count (fewer than half stayed connected)."""
    g = res.valid_rows.groupby(["omega", "controller"])[col].agg(["mean", "std"])
    n_all = res.rows.groupby(["omega", "controller"]).size()
    n_torn = res.fragmented.groupby([res.rows["omega"], res.rows["controller"]]).sum()
    counted = res.counted_cells
    names = res.controllers
    rows = []
    for w in sorted(res.rows["omega"].unique()):
        cells = []
        for c in names:
            n, torn = int(n_all[(w, c)]), int(n_torn[(w, c)])
            if not counted.loc[w, c]:
                cells.append(f"torn ({torn}/{n})")
            elif n - torn == 1:
                cells.append(f"{number(g.loc[(w, c), 'mean'])} (1 trial)")
            else:
                cells.append(f"{number(g.loc[(w, c), 'mean'])} ± {number(g.loc[(w, c), 'std'])}")
        rows.append([f"{w:.3f}", *cells])
    return table_lines(["omega (rad/s)", *names], rows)


def ratio_table(res: SweepResult) -> list[str]:
    """Per controller with a CBF: its deviation factor and its ratio to no CBF over the omegas."""
    r, dev = ratios(res), deviation(res)
    return table_lines(
        ["controller", "deviation factor", "mean ratio over omegas", "min", "max", "omega of min"],
        [
            [c, number(dev[c], 3), number(r[c].mean()), number(r[c].min()), number(r[c].max()), f"{r[c].idxmin():.3f}"]
            for c in r.columns
        ],
    )


def fragmented_note(res: SweepResult) -> str:
    """How many runs tore, by omega (or that none did)."""
    if not res.n_fragmented:
        return render("connected.md").rstrip("\n")
    by = res.rows[res.fragmented].groupby("omega").size()
    where = ", ".join(f"{w:.3f} ({n})" for w, n in by.items())
    return render("fragmented.md", n_fragmented=res.n_fragmented, n_runs=len(res.rows), where=where).rstrip("\n")


@dataclass
class Document:
    """The report being written into ``path`` from the sweeps under ``root``.

    It loads each sweep once (:meth:`get`), draws figures only when ``figures`` is set (the text
    does not depend on them), links files relative to the report, and collects the verdicts.
    """

    root: Path
    path: Path
    quick: bool
    figures: bool
    verdicts: list[list[str]] = field(default_factory=list)
    cache: dict[str, SweepResult] = field(default_factory=dict)

    def get(self, name: str) -> SweepResult:
        """The rows of sweep ``name`` for this report's design (quick or full)."""
        if name not in self.cache:
            self.cache[name] = SWEEPS[name].load(self.root, self.quick)
        return self.cache[name]

    def link(self, target: Path) -> str:
        return Path(os.path.relpath(target, self.path.parent)).as_posix()

    def figure(self, name: str, draw: Callable[[Path], None]) -> str:
        """The link to ``figures/<name>``, drawn by ``draw(path)`` first when the report makes figures."""
        target = self.root / "figures" / name
        if self.figures:
            target.parent.mkdir(parents=True, exist_ok=True)
            draw(target)
        return self.link(target)

    def data(self, *names: str) -> str:
        """Links to the named sweeps' results.csv."""
        return ", ".join(f"[{n}]({self.link(self.root / n / 'results.csv')})" for n in names)

    def verdict(self, claim: str, measured: str, criterion: str, ok: bool | str | None) -> None:
        """``ok``: True / False, None for "partly", or a string shown as it is (e.g. "reported")."""
        label = ok if isinstance(ok, str) else {True: "**yes**", False: "**no**", None: "**partly**"}[ok]
        self.verdicts.append([claim, measured, criterion, label])
