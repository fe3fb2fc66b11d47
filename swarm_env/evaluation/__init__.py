"""Frequency-response evaluation (section 3.4 and 4 of the paper): metrics, sweeps, results."""

from swarm_env.evaluation.results import COLUMNS, FrequencyResponse, SweepResult, plot_together
from swarm_env.evaluation.stats import (
    iqm,
    markdown_table,
    plot_learning_curves,
    plot_success_vs_gamma,
    stratified_bootstrap,
    summarize,
)
from swarm_env.evaluation.sweep import DEFAULT_OMEGAS, WorkerPool, frequency_sweep, simulate, timeseries
from swarm_env.metrics import analysis_window, lockin, rho_Tf, run_duration
from swarm_env.policies import PAPER_GAMMAS, Controller, SB3Policy, paper_controllers, resolve_controllers

__all__ = [
    "COLUMNS",
    "DEFAULT_OMEGAS",
    "PAPER_GAMMAS",
    "Controller",
    "FrequencyResponse",
    "SB3Policy",
    "SweepResult",
    "WorkerPool",
    "analysis_window",
    "frequency_sweep",
    "iqm",
    "lockin",
    "markdown_table",
    "paper_controllers",
    "plot_learning_curves",
    "plot_success_vs_gamma",
    "plot_together",
    "resolve_controllers",
    "rho_Tf",
    "run_duration",
    "simulate",
    "stratified_bootstrap",
    "summarize",
    "timeseries",
]
