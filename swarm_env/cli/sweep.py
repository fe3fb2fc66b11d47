"""``swarm-env sweep``, ``plot``, ``timeseries`` and ``reproduce``: the paper's frequency-response evaluation."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.cli._args import announce_compile, gammas, positive_floats, workers

QUICK: dict[str, Any] = {"omegas": [0.1, 0.3, 1.0, 3.0, 10.0], "trials": 3, "gammas": ["none", "0.1", "1", "5", "100"]}

#: SwarmConfig fields a sweep sets itself (or never uses): ``--set`` refuses them instead of recording a no-op.
_SWEEP_SETS = {
    "field": "the sweep drives the swarm with the periodic field (19); change A, wavelength or normalize_gradient instead",
    "field_period": "the sweep sets T_f = 2 pi / omega for every run; use --omegas",
    "max_steps": "the sweep sets each run's length (max(3 T_f, 30 s)); max_steps is the RL episode length",
}


def _sweep_controllers(args: argparse.Namespace, gs: list[float | None]) -> dict[str, Any]:
    """The paper's controllers for the gammas and --condition, plus any --policy."""
    from swarm_env.evaluation import paper_controllers

    conditions = list(dict.fromkeys(args.condition))
    controllers: dict[str, Any] = {}
    for cond in conditions:  # one condition: the paper's names; several: "gamma=5 sampled", ...
        controllers.update(paper_controllers(gs, condition=cond, suffix="" if len(conditions) == 1 else f" {cond}"))
    for spec in args.policy or []:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise argparse.ArgumentTypeError(
                f"--policy takes NAME=RUN_DIR (a swarm-env train folder) or NAME=PATH.zip (a saved SB3 model), got {spec!r}"
            )
        if not (Path(path).is_dir() or (path.endswith(".zip") and Path(path).is_file())):
            raise argparse.ArgumentTypeError(f"--policy {spec!r}: no run folder or model at {path}")
        (g,) = gammas([args.policy_gamma], "--policy-gamma")
        controllers[name] = {"policy": path, "gamma": g}
    return controllers


def _sweep_overrides(args: argparse.Namespace) -> dict[int, dict[str, Any]]:
    """--set FIELD=VALUE per case, validated against that case's SwarmConfig."""
    from swarm_env.config import SwarmConfig, parse_overrides

    for pair in args.set or []:
        name = pair.partition("=")[0].strip()
        if name in _SWEEP_SETS:
            raise argparse.ArgumentTypeError(f"--set {pair}: {_SWEEP_SETS[name]}")
    overrides = {}
    for case in args.case:
        try:
            overrides[case] = parse_overrides(args.set or [], SwarmConfig.paper_case(case))
        except ValueError as exc:
            raise ValueError(f"--case {case}: {exc}" if len(args.case) > 1 else str(exc)) from None
    return overrides


def _executor(args: argparse.Namespace, n_workers: int, stack: contextlib.ExitStack) -> object:
    """None (this process), a local WorkerPool, or a Dask client for --scheduler."""
    if not args.scheduler:
        if n_workers <= 1:
            return None
        from swarm_env.evaluation import WorkerPool

        return stack.enter_context(WorkerPool(n_workers))
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SystemExit('swarm-env sweep --scheduler needs dask: pip install "swarm-env[dask]"') from None
    if args.scheduler == "local":
        cluster = stack.enter_context(LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0"))
        return stack.enter_context(Client(cluster))
    try:
        return stack.enter_context(Client(args.scheduler, timeout="5s"))
    except OSError as exc:
        raise ValueError(f"--scheduler {args.scheduler}: cannot reach the Dask scheduler ({exc})") from None


def cmd_sweep(args: argparse.Namespace) -> int:
    from swarm_env.evaluation import DEFAULT_OMEGAS, PAPER_GAMMAS

    gs = gammas(args.gammas) if args.gammas else ([None, *PAPER_GAMMAS] if not args.quick else gammas(QUICK["gammas"]))
    omegas = (
        positive_floats(args.omegas, "--omegas") if args.omegas else (QUICK["omegas"] if args.quick else list(DEFAULT_OMEGAS))
    )
    trials = args.trials if args.trials is not None else (QUICK["trials"] if args.quick else 20)
    if trials < 1:
        raise argparse.ArgumentTypeError(f"--trials must be >= 1, got {trials}")
    controllers = _sweep_controllers(args, gs)
    overrides = _sweep_overrides(args)
    n_workers = workers(args)
    with contextlib.ExitStack() as stack:
        client = _executor(args, n_workers, stack)
        _run_sweeps(args, controllers, omegas, trials, Path(args.out), client, overrides)
    return 0


def _run_sweeps(
    args: argparse.Namespace, controllers: dict, omegas: list[float], trials: int, out: Path, client: object, overrides: dict
) -> None:
    from swarm_env.evaluation import frequency_sweep

    announce_compile()
    for case in args.case:
        folder = out if len(args.case) == 1 else out / f"case{case}"
        res = frequency_sweep(
            controllers,
            case=case,
            omegas=omegas,
            trials=trials,
            seed=args.seed,
            out=folder,
            backend=args.backend,
            progress=not args.no_progress,
            window_offset=args.window_offset,
            executor=client,
            max_batch=args.max_batch,
            condition=args.condition[0],
            **overrides[case],
        )
        res.plot(folder / "frequency_response.png", title=f"Case {case}: frequency response of the aspect ratio")
        print(f"case {case}: {len(res.rows)} rows -> {folder / 'results.csv'}, plot -> {folder / 'frequency_response.png'}")
        summary = res.summary_markdown()
        (folder / "summary.md").write_text(summary)
        print(summary)
        if res.n_fragmented:
            print(f"warning: {res.fragmented_warning()}", file=sys.stderr)


def cmd_plot(args: argparse.Namespace) -> int:
    from swarm_env.evaluation import SweepResult

    folders = []
    for p in map(Path, args.results):  # a multi-case sweep writes results/caseN/: plot each
        folders += [p] if (p / "results.csv").exists() else sorted(p.glob("case*/")) or [p]
    for folder in folders:
        if not (folder / "results.csv").exists():
            raise SystemExit(f"swarm-env plot: {folder} has no results.csv (run 'swarm-env sweep --out {folder}' first)")
        res = SweepResult.read(folder)
        path = folder / "frequency_response.png"
        res.plot(path, title=f"Case {res.config.get('case', '?')}: frequency response of the aspect ratio", logy=not args.linear)
        print(f"wrote {path}")
    return 0


def _plot_timeseries(df: Any, path: Path, case: int, trial: int, period: float, r_s: float, condition: str) -> None:
    """Fig. 3 (min distance) beside Fig. 4 (rho(t)) for one forcing period."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from swarm_env.evaluation.results import controller_style

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for name, g in df.groupby("controller", sort=False):
        gamma = g["gamma"].iloc[0]
        style = controller_style(str(name), None if pd.isna(gamma) else float(gamma), condition)
        axes[0].plot(g["t"], g["min_distance"], label=name, **style)
        axes[1].plot(g["t"], g["rho"], label=name, **style)
    axes[0].axhline(r_s, color="black", linestyle=":", label="r_s")
    axes[0].set(
        xlabel="t (s)",
        ylabel="minimum inter-robot distance (m)",
        title=f"Case {case}, trial {trial}: min distance, T_f = {period:g} s",
    )
    axes[1].set(xlabel="t (s)", ylabel="rho = l_y / l_x", title=f"Case {case}, trial {trial}: rho(t), T_f = {period:g} s")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cmd_timeseries(args: argparse.Namespace) -> int:
    from swarm_env import SwarmConfig
    from swarm_env.evaluation import paper_controllers, timeseries

    if args.duration is not None and not (np.isfinite(args.duration) and args.duration > 0):
        raise argparse.ArgumentTypeError(f"--duration must be > 0 seconds, got {args.duration}")
    gs = gammas(args.gammas) if args.gammas else [None, 0.1, 0.5, 1.0, 5.0, 100.0]
    controllers = paper_controllers(gs)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r_s = SwarmConfig.paper_case(args.case).r_s
    periods = positive_floats(args.periods, "--periods")
    announce_compile()
    for period in periods:
        df = timeseries(
            controllers,
            case=args.case,
            period=period,
            duration=args.duration,
            trial=args.trial,
            seed=args.seed,
            backend=args.backend,
            condition=args.condition,
        )
        stem = f"timeseries_case{args.case}_T{period:g}"
        df.to_csv(out / f"{stem}.csv", index=False)
        _plot_timeseries(df, out / f"{stem}.png", args.case, args.trial, period, r_s, args.condition)
        print(f"wrote {out / (stem + '.csv')} and .png")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from swarm_env.reproduce import SWEEPS, reproduce

    if args.max_batch < 1:
        raise argparse.ArgumentTypeError(f"--max-batch must be >= 1, got {args.max_batch}")
    unknown = [n for n in args.only or [] if n not in SWEEPS and n != "timeseries"]
    if unknown:
        raise argparse.ArgumentTypeError(f"--only: unknown experiment(s) {unknown}; choose from {', '.join(SWEEPS)}, timeseries")
    out = Path(args.out)
    n_workers = workers(args)

    def log(message: str) -> None:
        announce_compile()  # reproduce logs once it has checked its outputs, before each experiment runs
        print(message)

    with contextlib.ExitStack() as stack:
        pool = None
        if n_workers > 1:
            from swarm_env.evaluation import WorkerPool

            pool = stack.enter_context(WorkerPool(n_workers))
        path = reproduce(
            out,
            quick=args.quick,
            only=args.only,
            progress=not args.no_progress,
            max_batch=args.max_batch,
            report=args.report,
            executor=pool,
            log=log,
        )
    if path is not None:
        print(f"wrote {path} (figures in {out / 'figures'})")
    return 0


def add_sweep(sub: Any) -> None:
    s = sub.add_parser(
        "sweep",
        help="frequency-response sweep of the paper (writes results.csv, run.json, PNG)",
        description="Run the paper's gamma sweep: rho_Tf (eq. 20), lock-in gain/phase and min distance "
        "for every (controller, omega, trial). Resumes if --out already holds rows.",
    )
    s.add_argument("--case", type=int, nargs="+", default=[1], choices=[1, 2, 3], help="paper case(s) (default 1)")
    s.add_argument("--out", default="results", help="output folder (default results/)")
    s.add_argument(
        "--gammas",
        nargs="+",
        metavar="G",
        help="CBF gammas; 'none' = base model without CBF (default: none 0.1 0.5 1 5 10 20 100)",
    )
    s.add_argument("--omegas", nargs="+", metavar="W", help="forcing frequencies in rad/s (default: 15 log-spaced in [0.1, 10])")
    s.add_argument("--trials", type=int, help="random initial perturbations per point (default 20)")
    s.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    s.add_argument("--backend", choices=["exact", "cvxpy"], default="exact", help="CBF QP backend (default exact)")
    s.add_argument(
        "--quick",
        action="store_true",
        help="small default: gammas none 0.1 1 5 100, omegas 0.1 0.3 1 3 10, 3 trials (well under a minute)",
    )
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument(
        "--max-batch", type=int, default=1024, help="swarms simulated together (default 1024); rows are saved per batch"
    )
    s.add_argument(
        "--policy",
        action="append",
        metavar="NAME=PATH",
        help="also evaluate a trained policy: a swarm-env train folder (residual mode and normalization "
        "loaded from it) or an SB3 .zip (repeatable)",
    )
    s.add_argument(
        "--policy-gamma", default="5", metavar="G", help="CBF gamma for --policy models ('none': no filter; default 5)"
    )
    s.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes for the batches (default: the cores this machine gives the process; 1 runs them here)",
    )
    s.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="run batches on a Dask cluster: a scheduler address (tcp://...) or 'local' for a LocalCluster",
    )
    s.add_argument(
        "--window-offset",
        type=float,
        default=0.0,
        metavar="K",
        help="eq. (20) window K forcing periods before the last one (default 0: the last full period)",
    )
    s.add_argument(
        "--condition",
        "--cbf-condition",
        nargs="+",
        choices=["paper", "sampled"],
        default=["paper"],
        help="CBF condition(s): 'paper' (eq. 12, default) and/or 'sampled' (exact under the zero-order hold); "
        "two run both, named 'gamma=G paper' and 'gamma=G sampled'",
    )
    s.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="change a model parameter of the case: any SwarmConfig field, e.g. --set m=0.5 --set T_c=0.04 "
        "--set layout_center=8,0 (repeatable; validated; recorded in run.json)",
    )
    s.set_defaults(func=cmd_sweep)


def add_reproduce(sub: Any) -> None:
    rp = sub.add_parser(
        "reproduce",
        help="run the paper's section 4 (every case, Figs. 3-7, parameter studies) and write a Markdown report",
        description="Run the declarative list of sweeps in swarm_env.reproduce (resumable, one folder each) and "
        "write a report whose every number and verdict is computed from their results.csv files.",
    )
    rp.add_argument("--quick", action="store_true", help="5 omegas and 2 trials per sweep (under a minute on 2 idle cores)")
    rp.add_argument("--out", default="reproduction", help="output folder (default reproduction/)")
    rp.add_argument("--report", default=None, metavar="PATH", help="where to write the report (default OUT/report.md)")
    rp.add_argument("--only", nargs="+", metavar="NAME", help="run only these sweeps (folder names; 'timeseries' for Figs. 3-4)")
    rp.add_argument("--max-batch", type=int, default=1024, help="swarms simulated together (default 1024)")
    rp.add_argument("--no-progress", action="store_true", help="no progress bars")
    rp.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes (default: the cores available)")
    rp.set_defaults(func=cmd_reproduce)


def add_plot(sub: Any) -> None:
    pl = sub.add_parser(
        "plot",
        help="plot the frequency response of finished sweeps",
        description="Redraw frequency_response.png from results.csv in each folder.",
    )
    pl.add_argument("results", nargs="+", help="sweep output folder(s)")
    pl.add_argument("--linear", action="store_true", help="linear y axes (default: log y for rho_Tf and gain)")
    pl.set_defaults(func=cmd_plot)


def add_timeseries(sub: Any) -> None:
    t = sub.add_parser(
        "timeseries",
        help="time-domain runs: min distance (Fig. 3) and rho(t) (Fig. 4)",
        description="Minimum distance and aspect ratio over time for each controller at given periods.",
    )
    t.add_argument("--case", type=int, default=1, choices=[1, 2, 3], help="paper case (default 1)")
    t.add_argument("--trial", type=int, default=0, help="which trial's initial perturbation (default 0)")
    t.add_argument("--periods", nargs="+", default=["8", "0.5", "2"], help="forcing periods T_f in s (default 8 0.5 2)")
    t.add_argument("--gammas", nargs="+", metavar="G", help="default: none 0.1 0.5 1 5 100")
    t.add_argument("--duration", type=float, default=None, help="simulated seconds (default max(3 T_f, 30))")
    t.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    t.add_argument("--backend", choices=["exact", "cvxpy"], default="exact", help="CBF QP backend (default exact)")
    t.add_argument("--out", default="results", help="output folder (default results/)")
    t.add_argument(
        "--condition", "--cbf-condition", choices=["paper", "sampled"], default="paper", help="CBF condition (default: eq. 12)"
    )
    t.set_defaults(func=cmd_timeseries)
