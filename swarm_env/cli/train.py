"""``swarm-env train`` and ``evaluate``: one policy shared by all robots, behind the CBF filter."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from swarm_env.cli._args import announce_compile, gamma_or_none, gammas


def _as_flags(exc: Exception) -> str:
    """A parameter's name in an error message as the command-line flag that sets it."""
    msg = str(exc)
    for name in ("timesteps", "num_swarms", "n_steps", "batch_size", "n_epochs", "torch_threads", "max_episode_steps",
                 "learning_rate", "episodes", "condition"):  # fmt: skip
        if msg.startswith(name + " "):
            return "--" + name.replace("_", "-") + msg[len(name) :]
    return msg


def cmd_train(args: argparse.Namespace) -> int:
    from swarm_env.training import TrainConfig, train

    cfg = TrainConfig(
        task=args.task,
        algo=args.algo,
        timesteps=args.timesteps,
        gamma=gamma_or_none(args.gamma),
        condition=args.condition,
        case=args.case,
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
    announce_compile()
    out = train(cfg)
    import pandas as pd

    prog = pd.read_csv(out / "progress.csv")
    info = json.loads((out / "config.json").read_text())
    print(f"trained {cfg.algo} on {cfg.task} for {cfg.timesteps} robot-steps in {info['wall_time_s']:.0f} s "
          f"({info['robot_steps_per_s']:.0f} robot-steps/s); {len(prog)} swarm episodes -> {out}")  # fmt: skip
    if len(prog):
        last = prog.tail(10)  # as the progress bar: the mean of the last (up to) 10 episodes
        print(
            f"last {len(last)} episode{'s' if len(last) > 1 else ''}: return {last['return'].mean():.1f}, "
            f"success {last['success'].mean():.2f}, "
            f"collisions {int(prog['collisions'].sum())} in all, min distance {prog['min_distance'].min():.4f} m"
        )
    return 0


def _load_controller(spec: str) -> Any:
    """Load one controller (a run folder, a model .zip, base, base+cbf, random); raises on a bad one."""
    from swarm_env.evaluation.episodes import evaluation_controllers

    return evaluation_controllers({spec: spec})[0]


def _parse_policies(specs: list[str]) -> dict[str, str]:
    """--policy NAME=RUN_DIR | NAME=MODEL.zip | base | base+cbf | random, by name."""
    controllers: dict[str, str] = {}
    for spec in specs:
        name, sep, value = spec.partition("=")
        if not sep:
            name, value = spec, spec
        if value not in ("base", "base+cbf", "random") and not Path(value).exists():
            raise argparse.ArgumentTypeError(f"--policy {spec!r}: no run folder or model at {value}")
        controllers[name] = value
    return controllers


def cmd_evaluate(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.episodes import evaluate, plot_evaluation

    controllers = _parse_policies(args.policy)
    gs = gammas(args.gammas)
    if args.episodes < 1:
        raise argparse.ArgumentTypeError(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        raise argparse.ArgumentTypeError(f"--max-episode-steps must be >= 1, got {args.max_episode_steps}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise argparse.ArgumentTypeError(f"--out {out} is a file, not a folder")
    try:
        for value in controllers.values():
            _load_controller(value)  # load every policy before anything is written
    except (FileNotFoundError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"--policy: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    announce_compile()
    df = evaluate(
        controllers,
        task=args.task,
        gammas=gs,
        condition=args.condition,
        episodes=args.episodes,
        seed=args.seed,
        max_episode_steps=args.max_episode_steps,
        progress=not args.no_progress,
        config=args.case,
    )
    df.to_csv(out / "evaluation.csv", index=False)
    title = f"task {df.attrs.get('task', args.task)}: {args.episodes} episodes per point"
    plot_evaluation(df, out / "evaluation.png", title=title)
    table = df.groupby(["controller", "gamma"], dropna=False, sort=False)[
        ["return", "success", "collisions", "min_distance", "interventions", "fragmented"]
    ].mean()
    print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    print(f"wrote {out / 'evaluation.csv'} and {out / 'evaluation.png'}")
    return 0


def add_train(sub: Any) -> None:
    tr = sub.add_parser(
        "train",
        help="train one policy shared by all robots behind the CBF filter (stable-baselines3)",
        description="Train PPO or SAC on a task with RobotSlotVecEnv; writes model.zip, config.json, "
        "normalization.npz, progress.csv (and TensorBoard logs if installed) to --out.",
    )
    tr.add_argument("--task", default="gap", choices=["gap", "periodic", "source"], help="task (default gap)")
    tr.add_argument("--algo", default="ppo", choices=["ppo", "sac"], help="algorithm (default ppo)")
    tr.add_argument("--timesteps", type=int, default=500_000, help="robot-steps (default 500000; timings in docs/performance.md)")
    tr.add_argument("--gamma", default="5", help="CBF gamma, or 'none' for no filter (default 5)")
    tr.add_argument(
        "--condition", "--cbf-condition", choices=["paper", "sampled"], default="sampled", help="CBF condition (default sampled)"
    )
    tr.add_argument("--case", type=int, choices=[1, 2, 3], default=1, help="the paper's swarm to train on (default 1)")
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


def add_evaluate(sub: Any) -> None:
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
        "--condition", "--cbf-condition",
        choices=["paper", "sampled"],
        default=None,
        help="CBF condition (default: each run's own, sampled for base and random)",
    )
    ev.add_argument("--case", type=int, choices=[1, 2, 3], default=None, help="paper case (default: the runs' own, else 1)")
    ev.add_argument("--episodes", type=int, default=5, help="episodes per (controller, gamma) (default 5)")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--max-episode-steps", type=int, default=None, help="episode length (default: gap 1000, others 500)")
    ev.add_argument("--out", default="results/evaluation", help="output folder (default results/evaluation)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.set_defaults(func=cmd_evaluate)
