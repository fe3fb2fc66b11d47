"""The reproduction's plan: every experiment of the report as a declarative :class:`Sweep`.

:data:`SWEEPS` lists them by output folder; :data:`TIMESERIES_PERIODS` the time series of Figs. 3-4.
A quick run (:data:`QUICK_OMEGAS`, :data:`QUICK_TRIALS`) is a subset of the full design, so its
rows are the full run's rows bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.evaluation.results import SweepResult
from swarm_env.evaluation.sweep import DEFAULT_OMEGAS, frequency_sweep
from swarm_env.policies import PAPER_GAMMAS, paper_controllers

__all__ = [
    "ALT_GAMMAS",
    "OMEGA_T8",
    "QUICK_OMEGAS",
    "QUICK_TRIALS",
    "STUDY_GAMMAS",
    "SWEEPS",
    "TC_GAMMAS",
    "TIMESERIES_PERIODS",
    "Sweep",
    "timeseries_controllers",
]

#: The quick run's frequencies: 5 of the 15 defaults, so its rows are a subset of the full run's.
QUICK_OMEGAS = tuple(DEFAULT_OMEGAS[i] for i in (0, 4, 7, 10, 14))
QUICK_TRIALS = 2
#: The controllers of the alternative readings, of the m and eta studies and of the T_c study.
ALT_GAMMAS: tuple[float | None, ...] = (None, 0.5, 5.0)
STUDY_GAMMAS: tuple[float | None, ...] = (None, 0.5, 1.0, 5.0, 10.0, 20.0)
TC_GAMMAS: tuple[float | None, ...] = (None, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0)
#: The forcing frequency of Fig. 3 (T_f = 8 s), rounded as the sweeps' omegas are.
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


def timeseries_controllers() -> dict[str, Any]:
    """The controllers of the time series (the paper's suite), by name: the summary's gammas."""
    return paper_controllers()
