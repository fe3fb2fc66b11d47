"""``swarm-env reproduce``: the paper's section 4 as a declarative list of sweeps and a generated report.

Every experiment is a :class:`Sweep` (a call of :func:`~swarm_env.evaluation.frequency_sweep` with
its own output folder) or a time series (:func:`~swarm_env.evaluation.timeseries`). The report
(:func:`write_report`) reads only the files the sweeps write (``results.csv``, ``run.json``) and the
time-series summary, and computes every number and every verdict from them with the criteria it
prints, so it can be regenerated, and checked, from those files alone.

    swarm-env reproduce --quick --out reproduction-quick   # 5 omegas, 2 trials per point
    swarm-env reproduce --out reproduction                  # the full protocol (20 trials)

Sweeps resume like ``swarm-env sweep`` (keyed on their run.json); a quick run's rows are the full
run's rows for trials 0-1 at 5 of the 15 frequencies, bit for bit.

The package's modules, each one job: :mod:`~swarm_env.reproduce.plan` (the sweeps),
:mod:`~swarm_env.reproduce.run` (running them), :mod:`~swarm_env.reproduce.statistics` (the
numbers), :mod:`~swarm_env.reproduce.figures`, and the report (:mod:`~swarm_env.reproduce.report`
and :mod:`~swarm_env.reproduce.studies`, one function per section, with its prose in
``templates/*.md`` and its tables in :mod:`~swarm_env.reproduce.markdown`).
"""

from swarm_env.reproduce.markdown import mean_std_table, ratio_table
from swarm_env.reproduce.plan import (
    ALT_GAMMAS,
    OMEGA_T8,
    QUICK_OMEGAS,
    QUICK_TRIALS,
    STUDY_GAMMAS,
    SWEEPS,
    TC_GAMMAS,
    TIMESERIES_PERIODS,
    Sweep,
)
from swarm_env.reproduce.report import write_report
from swarm_env.reproduce.run import check_output, reproduce, run_timeseries
from swarm_env.reproduce.statistics import (
    KEEP_TOL,
    SAME,
    crossing,
    deviation,
    kept,
    means,
    ratios,
    shape,
    threshold,
    threshold_spread,
)

__all__ = [
    "ALT_GAMMAS",
    "KEEP_TOL",
    "OMEGA_T8",
    "QUICK_OMEGAS",
    "QUICK_TRIALS",
    "SAME",
    "STUDY_GAMMAS",
    "SWEEPS",
    "TC_GAMMAS",
    "TIMESERIES_PERIODS",
    "Sweep",
    "check_output",
    "crossing",
    "deviation",
    "kept",
    "mean_std_table",
    "means",
    "ratio_table",
    "ratios",
    "reproduce",
    "run_timeseries",
    "shape",
    "threshold",
    "threshold_spread",
    "write_report",
]
