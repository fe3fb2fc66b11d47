"""``swarm-env`` command line: frequency-response sweeps, plots and time series of the paper."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

QUICK: dict[str, Any] = {"omegas": [0.1, 0.3, 1.0, 3.0, 10.0], "trials": 3, "gammas": ["none", "0.1", "1", "5", "100"]}


def _gammas(values: list[str], flag: str = "--gammas") -> list[float | None]:
    out: list[float | None] = []
    for v in values:
        if v.lower() in ("none", "off", "nocbf"):
            out.append(None)
            continue
        try:
            g = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} takes numbers > 0 or 'none', got {v!r}") from None
        if not (np.isfinite(g) and g > 0):
            raise argparse.ArgumentTypeError(f"{flag} takes numbers > 0 or 'none', got {v!r}")
        out.append(g)
    return out


def _positive_floats(values: list[str], name: str) -> list[float]:
    try:
        out = [float(v) for v in values]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} takes positive numbers, got {values!r}") from None
    if not out or any(not (np.isfinite(v) and v > 0) for v in out):
        raise argparse.ArgumentTypeError(f"{name} takes positive numbers, got {values!r}")
    return out


def _workers(args: argparse.Namespace) -> int:
    """--workers: an int >= 1, default the cores this process may use (1 with --scheduler, whose cluster has its own)."""
    if args.workers is None:
        if getattr(args, "scheduler", None):
            return 1
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if args.workers < 1:
        raise argparse.ArgumentTypeError(f"--workers must be >= 1 (worker processes), got {args.workers}")
    if getattr(args, "scheduler", None) and args.workers > 1:
        raise argparse.ArgumentTypeError("give --workers or --scheduler, not both (the Dask cluster has its own workers)")
    return int(args.workers)


#: SwarmConfig fields a sweep sets itself (or never uses): ``--set`` refuses them instead of recording a no-op.
_SWEEP_SETS = {
    "field": "the sweep drives the swarm with the periodic field (19); change A, wavelength or normalize_gradient instead",
    "field_period": "the sweep sets T_f = 2 pi / omega for every run; use --omegas",
    "max_steps": "the sweep sets each run's length (max(3 T_f, 30 s)); max_steps is the RL episode length",
}


def cmd_sweep(args: argparse.Namespace) -> int:
    from swarm_env.evaluation import DEFAULT_OMEGAS, PAPER_GAMMAS, paper_controllers

    gammas = _gammas(args.gammas) if args.gammas else ([None, *PAPER_GAMMAS] if not args.quick else _gammas(QUICK["gammas"]))
    omegas = (
        _positive_floats(args.omegas, "--omegas") if args.omegas else (QUICK["omegas"] if args.quick else list(DEFAULT_OMEGAS))
    )
    trials = args.trials if args.trials is not None else (QUICK["trials"] if args.quick else 20)
    if trials < 1:
        raise argparse.ArgumentTypeError(f"--trials must be >= 1, got {trials}")
    conditions = list(dict.fromkeys(args.cbf_condition))
    controllers: dict[str, Any] = {}
    for cond in conditions:  # one condition: the paper's names; several: "gamma=5 sampled", ...
        controllers.update(paper_controllers(gammas, condition=cond, suffix="" if len(conditions) == 1 else f" {cond}"))
    for spec in args.policy or []:
        name, sep, path = spec.partition("=")
        if not sep or not name or not (path.endswith(".zip") or Path(path).is_dir()):
            raise argparse.ArgumentTypeError(
                f"--policy takes NAME=RUN_DIR (a swarm-env train folder) or NAME=PATH.zip (a saved SB3 model), got {spec!r}"
            )
        (g,) = _gammas([args.policy_gamma], "--policy-gamma")
        controllers[name] = {"policy": path, "gamma": g}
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
    out = Path(args.out)
    workers = _workers(args)
    with contextlib.ExitStack() as stack:
        client = None
        if workers > 1 and not args.scheduler:
            from swarm_env.evaluation import WorkerPool

            client = stack.enter_context(WorkerPool(workers))
        if args.scheduler:
            try:
                from distributed import Client, LocalCluster
            except ImportError:
                raise SystemExit('swarm-env sweep --scheduler needs dask: pip install "swarm-env[dask]"') from None
            if args.scheduler == "local":
                cluster = stack.enter_context(LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0"))
                client = stack.enter_context(Client(cluster))
            else:
                try:
                    client = stack.enter_context(Client(args.scheduler, timeout="5s"))
                except OSError as exc:
                    raise ValueError(f"--scheduler {args.scheduler}: cannot reach the Dask scheduler ({exc})") from None
        _run_sweeps(args, controllers, omegas, trials, out, client, overrides)
    return 0


def _run_sweeps(
    args: argparse.Namespace, controllers: dict, omegas: list[float], trials: int, out: Path, client: object, overrides: dict
) -> None:
    from swarm_env.evaluation import frequency_sweep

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
            cbf_condition=args.cbf_condition[0],
            **overrides[case],
        )
        res.plot(folder / "frequency_response.png", title=f"Case {case}: frequency response of the aspect ratio")
        print(f"case {case}: {len(res.rows)} rows -> {folder / 'results.csv'}, plot -> {folder / 'frequency_response.png'}")
        summary = res.summary_markdown()
        (folder / "summary.md").write_text(summary)
        print(summary)
        if res.n_fragmented:
            print(
                f"warning: {res.n_fragmented} of {len(res.rows)} runs fragmented (their swarm was torn: some robots never came "
                "within r_v of the rest during the measurement window); they are left out of the means, the plot and summary.md",
                file=sys.stderr,
            )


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


def cmd_timeseries(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    from swarm_env import SwarmConfig
    from swarm_env.evaluation import paper_controllers, timeseries
    from swarm_env.evaluation.results import controller_style

    if args.duration is not None and not (np.isfinite(args.duration) and args.duration > 0):
        raise argparse.ArgumentTypeError(f"--duration must be > 0 seconds, got {args.duration}")

    gammas = _gammas(args.gammas) if args.gammas else [None, 0.1, 0.5, 1.0, 5.0, 100.0]
    controllers = paper_controllers(gammas)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    r_s = SwarmConfig.paper_case(args.case).r_s
    periods = _positive_floats(args.periods, "--periods")
    for period in periods:
        df = timeseries(
            controllers,
            case=args.case,
            period=period,
            duration=args.duration,
            trial=args.trial,
            seed=args.seed,
            backend=args.backend,
            cbf_condition=args.cbf_condition,
        )
        stem = f"timeseries_case{args.case}_T{period:g}"
        df.to_csv(out / f"{stem}.csv", index=False)
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for name, g in df.groupby("controller", sort=False):
            gamma = g["gamma"].iloc[0]
            style = controller_style(str(name), None if pd.isna(gamma) else float(gamma), args.cbf_condition)
            axes[0].plot(g["t"], g["min_distance"], label=name, **style)
            axes[1].plot(g["t"], g["rho"], label=name, **style)
        axes[0].axhline(r_s, color="black", linestyle=":", label="r_s")
        axes[0].set(
            xlabel="t (s)",
            ylabel="minimum inter-robot distance (m)",
            title=f"Case {args.case}, trial {args.trial}: min distance, T_f = {period:g} s",
        )
        axes[1].set(
            xlabel="t (s)", ylabel="rho = l_y / l_x", title=f"Case {args.case}, trial {args.trial}: rho(t), T_f = {period:g} s"
        )
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"{stem}.png", dpi=110)
        plt.close(fig)
        print(f"wrote {out / (stem + '.csv')} and .png")
    return 0


def cmd_safety(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.safety import safety_markdown, safety_table

    gammas = _gammas(args.gammas) if args.gammas else [None, 0.5, 1.0, 5.0, 20.0, 100.0]
    for name, value in (("--seeds", args.seeds), ("--steps", args.steps)):
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {value}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    df = safety_table(
        args.case, gammas, args.cbf_condition, seeds=range(args.seeds), steps=args.steps, progress=not args.no_progress
    )
    df.to_csv(out / "safety.csv", index=False)
    (out / "safety.md").write_text(safety_markdown(df))
    print(safety_markdown(df))
    print(f"wrote {out / 'safety.csv'} and {out / 'safety.md'}")
    return 0


def _gamma_or_none(value: str) -> float | None:
    (g,) = _gammas([value], "--gamma")
    return g


def _as_flags(exc: Exception) -> str:
    """A parameter's name in an error message as the command-line flag that sets it."""
    msg = str(exc)
    for name in ("timesteps", "num_swarms", "n_steps", "batch_size", "n_epochs", "torch_threads", "max_episode_steps",
                 "learning_rate", "episodes", "cbf_condition"):  # fmt: skip
        if msg.startswith(name + " "):
            return "--" + name.replace("_", "-") + msg[len(name) :]
    return msg


def cmd_train(args: argparse.Namespace) -> int:
    from swarm_env.training import TrainConfig, train

    cfg = TrainConfig(
        task=args.task,
        algo=args.algo,
        timesteps=args.timesteps,
        gamma=_gamma_or_none(args.gamma),
        cbf_condition=args.cbf_condition,
        residual=args.residual,
        num_swarms=args.num_swarms,
        seed=args.seed,
        out=args.out or f"runs/{args.task}-{args.algo}{'-residual' if args.residual else ''}",
        max_episode_steps=args.max_episode_steps,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        torch_threads=args.torch_threads,
        progress=not args.no_progress,
    )
    try:
        cfg.validate()
    except ValueError as exc:
        raise argparse.ArgumentTypeError(_as_flags(exc)) from None
    out = train(cfg)
    import pandas as pd

    prog = pd.read_csv(out / "progress.csv")
    info = __import__("json").loads((out / "config.json").read_text())
    print(f"trained {cfg.algo} on {cfg.task} for {cfg.timesteps} robot-steps in {info['wall_time_s']:.0f} s "
          f"({info['robot_steps_per_s']:.0f} robot-steps/s); {len(prog)} swarm episodes -> {out}")  # fmt: skip
    if len(prog):
        last = prog.tail(max(1, len(prog) // 5))
        print(
            f"last {len(last)} episode{'s' if len(last) > 1 else ''}: return {last['return'].mean():.1f}, "
            f"success {last['success'].mean():.2f}, "
            f"collisions {int(prog['collisions'].sum())} in all, min distance {prog['min_distance'].min():.4f} m"
        )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.episodes import evaluate, plot_evaluation

    controllers: dict[str, Any] = {}
    for spec in args.policy:
        name, sep, value = spec.partition("=")
        if not sep:
            name, value = spec, spec
        if value not in ("base", "base+cbf", "random") and not Path(value).exists():
            raise argparse.ArgumentTypeError(f"--policy {spec!r}: no run folder or model at {value}")
        controllers[name] = value
    gammas = _gammas(args.gammas)
    if args.episodes < 1:
        raise argparse.ArgumentTypeError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        raise argparse.ArgumentTypeError(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise argparse.ArgumentTypeError(f"--out {out} is a file, not a folder")
    try:
        from swarm_env.evaluation.episodes import evaluation_controllers

        evaluation_controllers(controllers)  # load every policy before anything is written
    except (FileNotFoundError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"--policy: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    df = evaluate(
        controllers,
        task=args.task,
        gammas=gammas,
        condition=args.cbf_condition,
        episodes=args.episodes,
        seed=args.seed,
        max_episode_steps=args.max_episode_steps,
        progress=not args.no_progress,
    )
    df.to_csv(out / "evaluation.csv", index=False)
    plot_evaluation(
        df, out / "evaluation.png", title=f"task {df.attrs.get('task', args.task)}: {args.episodes} episodes per point"
    )
    table = df.groupby(["controller", "gamma"], dropna=False, sort=False)[
        ["return", "success", "collisions", "min_distance", "interventions", "fragmented"]
    ].mean()
    print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    print(f"wrote {out / 'evaluation.csv'} and {out / 'evaluation.png'}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from swarm_env.reproduce import SWEEPS, reproduce

    if args.max_batch < 1:
        raise argparse.ArgumentTypeError(f"--max-batch must be >= 1, got {args.max_batch}")
    unknown = [n for n in args.only or [] if n not in SWEEPS and n != "timeseries"]
    if unknown:
        raise argparse.ArgumentTypeError(f"--only: unknown experiment(s) {unknown}; choose from {', '.join(SWEEPS)}, timeseries")
    out = Path(args.out)
    workers = _workers(args)
    with contextlib.ExitStack() as stack:
        pool = None
        if workers > 1:
            from swarm_env.evaluation import WorkerPool

            pool = stack.enter_context(WorkerPool(workers))
        path = reproduce(
            out,
            quick=args.quick,
            only=args.only,
            progress=not args.no_progress,
            max_batch=args.max_batch,
            report=args.report,
            executor=pool,
        )
    if path is not None:
        print(f"wrote {path} (figures in {out / 'figures'})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-env", description=__doc__)
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (before the command)")
    sub = p.add_subparsers(dest="command", required=True)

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

    rp = sub.add_parser(
        "reproduce",
        help="run the paper's section 4 (every case, Figs. 3-7, parameter studies) and write a Markdown report",
        description="Run the declarative list of sweeps in swarm_env.reproduce (resumable, one folder each) and "
        "write a report whose every number and verdict is computed from their results.csv files.",
    )
    rp.add_argument("--quick", action="store_true", help="5 omegas and 2 trials per sweep (75-110 s on 2 cores)")
    rp.add_argument("--out", default="reproduction", help="output folder (default reproduction/)")
    rp.add_argument("--report", default=None, metavar="PATH", help="where to write the report (default OUT/report.md)")
    rp.add_argument("--only", nargs="+", metavar="NAME", help="run only these sweeps (folder names; 'timeseries' for Figs. 3-4)")
    rp.add_argument("--max-batch", type=int, default=1024, help="swarms simulated together (default 1024)")
    rp.add_argument("--no-progress", action="store_true", help="no progress bars")
    rp.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes (default: the cores available)")
    rp.set_defaults(func=cmd_reproduce)

    pl = sub.add_parser(
        "plot",
        help="plot the frequency response of finished sweeps",
        description="Redraw frequency_response.png from results.csv in each folder.",
    )
    pl.add_argument("results", nargs="+", help="sweep output folder(s)")
    pl.add_argument("--linear", action="store_true", help="linear y axes (default: log y for rho_Tf and gain)")
    pl.set_defaults(func=cmd_plot)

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
    t.add_argument("--cbf-condition", choices=["paper", "sampled"], default="paper", help="CBF condition (default paper: eq. 12)")
    t.set_defaults(func=cmd_timeseries)

    sf = sub.add_parser(
        "safety",
        help="adversarial policies against the CBF filter: distances at and between samples, infeasible QPs",
        description="Run the five full-force adversaries (field, bang_bang, implode, rush, swap) behind each "
        "(case, gamma, condition) and without a filter; write safety.csv and safety.md.",
    )
    sf.add_argument("--case", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3], help="paper case(s) (default 1 2 3)")
    sf.add_argument("--gammas", nargs="+", metavar="G", help="CBF gammas; 'none' = no filter (default: none 0.5 1 5 20 100)")
    sf.add_argument("--cbf-condition", nargs="+", choices=["paper", "sampled"], default=["paper", "sampled"])
    sf.add_argument("--seeds", type=int, default=3, help="perturbed starts per run (default 3)")
    sf.add_argument("--steps", type=int, default=300, help="control periods per run (default 300 = 6 s)")
    sf.add_argument("--out", default="results/safety", help="output folder (default results/safety)")
    sf.add_argument("--no-progress", action="store_true", help="no progress bar")
    sf.set_defaults(func=cmd_safety)

    tr = sub.add_parser(
        "train",
        help="train one policy shared by all robots behind the CBF filter (stable-baselines3)",
        description="Train PPO or SAC on a task with RobotSlotVecEnv; writes model.zip, config.json, "
        "normalization.npz, progress.csv (and TensorBoard logs if installed) to --out.",
    )
    tr.add_argument("--task", default="gap", choices=["gap", "periodic", "source"], help="task (default gap)")
    tr.add_argument("--algo", default="ppo", choices=["ppo", "sac"], help="algorithm (default ppo)")
    tr.add_argument("--timesteps", type=int, default=500_000, help="robot-steps (default 500000: about 25 s on 2 idle cores)")
    tr.add_argument("--gamma", default="5", help="CBF gamma, or 'none' for no filter (default 5)")
    tr.add_argument("--cbf-condition", choices=["paper", "sampled"], default="sampled", help="CBF condition (default sampled)")
    tr.add_argument("--residual", action="store_true", help="actions correct the base model")
    tr.add_argument("--num-swarms", type=int, default=8, help="swarms simulated together (default 8 = 160 slots)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--max-episode-steps", type=int, default=None, help="episode length (default: gap 1000, others 500)")
    tr.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per slot (default 64)")
    tr.add_argument("--batch-size", type=int, default=2048, help="minibatch size (default 2048)")
    tr.add_argument("--torch-threads", type=int, default=1, help="torch threads (default 1: fastest on 2 cores)")
    tr.add_argument("--out", default=None, help="run folder (default runs/TASK-ALGO[-residual])")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.set_defaults(func=cmd_train)

    ev = sub.add_parser(
        "evaluate",
        help="episode return, success and safety of controllers on a task, against gamma",
        description="Evaluate controllers (NAME=DIR for a training run, base, base+cbf, random) over episodes; "
        "writes evaluation.csv and evaluation.png.",
    )
    ev.add_argument(
        "--policy",
        nargs="+",
        default=["base", "random"],
        help="NAME=RUN_DIR (or NAME=MODEL.zip), base (the paper's controller; behind the filter at each --gammas), "
        "random (default: base random)",
    )
    ev.add_argument("--task", default=None, choices=["gap", "periodic", "source"], help="task (default: the run's, else gap)")
    ev.add_argument("--gammas", nargs="+", default=["5"], metavar="G", help="CBF gammas; 'none' = no filter (default 5)")
    ev.add_argument(
        "--cbf-condition",
        choices=["paper", "sampled"],
        default=None,
        help="CBF condition (default: each run's own, sampled for base and random)",
    )
    ev.add_argument("--episodes", type=int, default=5, help="episodes per (controller, gamma) (default 5)")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--max-episode-steps", type=int, default=None, help="episode length (default: gap 1000, others 500)")
    ev.add_argument("--out", default="results/evaluation", help="output folder (default results/evaluation)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.set_defaults(func=cmd_evaluate)
    return p


def _rows_saved(args: argparse.Namespace) -> int:
    """Rows of results.csv in the command's output folder(s) (for the interrupt message)."""
    out = getattr(args, "out", None)
    if not out:
        return 0
    files = [Path(out) / "results.csv", *Path(out).glob("*/results.csv")] if Path(out).is_dir() else []
    return sum(max(0, len(f.read_text().splitlines()) - 1) for f in files if f.exists())


def main(argv: list[str] | None = None) -> int:
    """Run a command. Errors are one line naming the flag or file: exit 2 for bad input, 1 for a
    failure at run time; ``--debug`` (or SWARM_ENV_DEBUG=1) shows the traceback instead."""
    import os

    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.debug or bool(os.environ.get("SWARM_ENV_DEBUG"))
    prefix = f"swarm-env {args.command}: "
    try:
        return args.func(args)
    except KeyboardInterrupt:
        if debug:
            raise
        saved = _rows_saved(args)
        tail = (
            f"{saved} rows saved; rerun the same command to resume"
            if args.command in ("sweep", "reproduce")
            else "nothing resumable"
        )
        print(f"{prefix}interrupted: {tail}", file=sys.stderr)
        return 130
    except (argparse.ArgumentTypeError, ValueError, TypeError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        if debug:
            raise
        parser.exit(2, f"{prefix}error: {exc}\n")
    except Exception as exc:  # a failure at run time: one line, the traceback with --debug
        if debug:
            raise
        print(f"{prefix}error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)", file=sys.stderr)
        return 1
    return 1


if __name__ == "__main__":
    sys.exit(main())
