"""``swarm-env train`` and ``evaluate``: one policy shared by all robots, behind the CBF filter."""

from __future__ import annotations

import argparse
import glob
import json
import math
import re
from pathlib import Path
from typing import Any

from swarm_env.cli._args import announce_compile, gamma_or_none, gammas


def _as_flags(exc: Exception) -> str:
    """The parameters' names in an error message as the command-line flags that set them."""
    msg = str(exc)
    for name in ("timesteps", "num_swarms", "n_steps", "batch_size", "n_epochs", "torch_threads", "max_episode_steps",
                 "learning_rate", "episodes", "condition", "intervention_penalty", "eval_every", "eval_episodes",
                 "gamma", "warm_start", "residual_to", "correction_scale", "penalty_beyond_teacher", "observe_situation",
                 "reward", "discount", "log_std_init"):  # fmt: skip
        flag = "--" + name.replace("_", "-")
        if msg.startswith(name + " "):
            msg = flag + msg[len(name) :]
        if "_" in name:  # an identifier, not a word of the prose: named anywhere in the message
            msg = re.sub(rf"(?<![\w-]){name}\b", flag, msg)
    return msg


def _reward_weight(text: str) -> tuple[str, float]:
    """--reward's KEY=VALUE: a RewardWeights field and a finite number."""
    key, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = float("nan")
    if not sep or not key or not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"a reward weight is KEY=VALUE with a finite number (e.g. torn=0), got {text!r}")
    return key, number


def _correction_scale(words: list[str] | None) -> float | dict[str, float] | None:
    """--correction-scale's words as TrainConfig.correction_scale: one number, or MODE=NUMBER per mode (e.g.
    dock=0.1 convoy=0.3); TrainConfig's check then names the modes of the controller corrected."""
    if words is None:
        return None
    usage = f"--correction-scale takes one number or one MODE=NUMBER per mode (e.g. dock=0.1 convoy=0.3), got {' '.join(words)!r}"
    pairs = [w.partition("=") for w in words]
    try:
        if len(words) == 1 and not pairs[0][1]:
            return float(words[0])
        if not all(sep and key for key, sep, _ in pairs) or len({key for key, _, _ in pairs}) != len(pairs):
            raise ValueError
        return {key: float(value) for key, _, value in pairs}
    except ValueError:
        raise argparse.ArgumentTypeError(usage) from None


def cmd_train(args: argparse.Namespace) -> int:
    from swarm_env.training import TrainConfig, train, train_seeds

    cfg = TrainConfig(
        task=args.task,
        algo=args.algo,
        timesteps=args.timesteps,
        gamma=args.gamma if ":" in args.gamma else gamma_or_none(args.gamma),
        intervention_penalty=args.intervention_penalty,
        condition=args.condition,
        case=args.case,
        residual=args.residual,
        num_swarms=args.num_swarms,
        seed=args.seed if args.seeds is None else args.seeds[0],
        out=args.out or f"runs/{args.task}-{args.algo}",
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
        max_episode_steps=args.max_episode_steps,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        torch_threads=args.torch_threads,
        warm_start={None: "auto", "none": None}.get(args.warm_start, args.warm_start),
        residual_to={None: "auto", "none": None}.get(args.residual_to, args.residual_to),
        correction_scale=_correction_scale(args.correction_scale),
        penalty_beyond_teacher=args.penalty_beyond_teacher,
        observe_situation=args.observe_situation,
        reward="auto",
        discount=args.discount,
        log_std_init=args.log_std_init,
        progress=not args.no_progress,
    )
    if args.reward is not None:  # over the weights the controller corrected trains with
        own = cfg.resolved().reward
        cfg.reward = {**(own if isinstance(own, dict) else {}), **dict(args.reward)}
    try:
        cfg.validate()
    except ValueError as exc:
        raise argparse.ArgumentTypeError(_as_flags(exc)) from None
    if args.seeds is not None and len(set(args.seeds)) != len(args.seeds):
        raise argparse.ArgumentTypeError(f"--seeds must be distinct, got {args.seeds}")
    announce_compile()
    if args.seeds is not None:
        from swarm_env.policies.sb3 import run_state

        kept = {Path(cfg.out) / f"seed{s}" for s in args.seeds if run_state(Path(cfg.out) / f"seed{s}") == "finished"}
        for folder in train_seeds(cfg, args.seeds):
            _report_run(cfg, folder, kept=folder in kept)
        return 0
    _report_run(cfg, train(cfg))
    return 0


def _report_run(cfg: Any, out: Path, kept: bool = False) -> None:
    import pandas as pd

    prog = pd.read_csv(out / "progress.csv")
    info = json.loads((out / "config.json").read_text())
    done = "kept the finished run (same settings) of" if kept else "trained"
    episodes = f"{len(prog)} swarm episodes" if len(prog) else "no swarm episode ended within the budget"
    print(f"{done} {cfg.algo} on {cfg.task} for {cfg.timesteps} robot-steps in {info['wall_time_s']:.0f} s "
          f"({info['robot_steps_per_s']:.0f} robot-steps/s); {episodes} -> {out}")  # fmt: skip
    if len(prog):
        last = prog.tail(10)  # as the progress bar: the mean of the last (up to) 10 episodes
        print(
            f"last {len(last)} episode{'s' if len(last) > 1 else ''}: return {last['return'].mean():.1f}, "
            f"success {last['success'].mean():.2f}, "
            f"collisions {int(prog['collisions'].sum())} in all, min distance {prog['min_distance'].min():.4f} m"
        )


#: Controllers named on the command line without a run folder.
HAND_WRITTEN = ("base", "base+cbf", "random", "field", "field+base", "convoy", "convoy+base", "dock", "dock+base")


def _load_controller(spec: str) -> Any:
    """Load one controller (a run folder, a model .zip, base, base+cbf, random); raises on a bad one."""
    from swarm_env.evaluation.episodes import evaluation_controllers

    return evaluation_controllers({spec: spec})[0]


def _parse_policies(specs: list[str]) -> dict[str, Any]:
    """--policy NAME=RUN_DIR | NAME=MODEL.zip | NAME='PATTERN' | base | base+cbf | random, by name (a
    glob pattern such as runs/gap-ppo/seed*/best: its run folders, one run each)."""
    controllers: dict[str, Any] = {}
    for spec in specs:
        name, sep, value = spec.partition("=")
        if not sep:
            name, value = spec, spec
        if value not in HAND_WRITTEN and not Path(value).exists() and any(c in value for c in "*?["):
            found = sorted(glob.glob(value))
            if not found:
                raise argparse.ArgumentTypeError(f"--policy {spec!r}: the pattern {value} matches no run folder")
            controllers[name] = found
            continue
        if value not in HAND_WRITTEN and not Path(value).exists():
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
        from swarm_env.evaluation.episodes import expand_runs

        for _, _, value in expand_runs(controllers):
            _load_controller(value)  # load every policy before anything is written
    except (FileNotFoundError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"--policy: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    done, save = _partial(out, args)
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
        done=done,
        on_result=save,
    )
    df.to_csv(out / "evaluation.csv", index=False)
    for name in PARTIAL:
        (out / name).unlink(missing_ok=True)
    title = f"task {df.attrs.get('task', args.task)}: {args.episodes} episodes per point"
    plot_evaluation(df, out / "evaluation.png", title=title)
    written = _write_summary(df, controllers, out, title)
    table = df.groupby(["controller", "gamma"], dropna=False, sort=False)[
        ["return", "success", "collisions", "min_distance", "interventions", "fragmented"]
    ].mean()
    print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    print(f"wrote {', '.join(str(out / f) for f in ['evaluation.csv', 'evaluation.png', *written])}")
    return 0


#: evaluate's rows so far and the command they belong to, in --out until it finishes (an interrupted call resumes).
PARTIAL = ("evaluation.partial.csv", "evaluation.partial.json")


def _partial(out: Path, args: argparse.Namespace) -> tuple[Any, Any]:
    """The rows an interrupted run of the same command left in ``out`` (or None) and the callback that appends
    each finished (controller, run)'s rows there; refuses a partial evaluation of another command."""
    import json

    import pandas as pd

    keys = ("policy", "task", "gammas", "condition", "episodes", "seed", "max_episode_steps", "case")
    command = json.loads(json.dumps({k: getattr(args, k) for k in keys}))
    rows, meta = out / PARTIAL[0], out / PARTIAL[1]
    done = None
    if meta.exists():
        if json.loads(meta.read_text()) != command:
            raise argparse.ArgumentTypeError(
                f"--out {out} holds a partial evaluation of another command ({meta}); remove it or use another --out"
            )
        if rows.exists():
            done = pd.read_csv(rows, dtype={"controller": str, "run": str})
            print(f"resuming: {done.groupby(['controller', 'run']).ngroups} (controller, run) pairs already evaluated")
    else:
        rows.unlink(missing_ok=True)
        meta.write_text(json.dumps(command))

    def save(new: Any) -> None:
        new.to_csv(rows, mode="a", header=not rows.exists(), index=False)

    return done, save


def _write_summary(df: Any, controllers: dict[str, Any], out: Path, title: str) -> list[str]:
    """summary.csv / summary.md (interquartile mean of success with stratified-bootstrap 95 %
    intervals and the paired difference to the base model), success_vs_gamma.png, and
    learning_curves.png from the runs' eval.csv files; returns the file names written."""
    import pandas as pd

    from swarm_env.evaluation import stats
    from swarm_env.evaluation.episodes import expand_runs

    baseline = "base" if "base" in set(df["controller"]) else None
    summary = stats.summarize(df, metric="success", baseline=baseline)
    summary.to_csv(out / "summary.csv", index=False)
    against = "diff: the paired difference to base on the same start states" if baseline else "no diff (base not evaluated)"
    intro = f"{title}. Success: interquartile mean over runs x episodes [stratified-bootstrap 95 % interval]; {against}.\n\n"
    (out / "summary.md").write_text(intro + stats.markdown_table(summary) + "\n")
    stats.plot_success_vs_gamma(summary, out / "success_vs_gamma.png", title=title)
    written = ["summary.csv", "summary.md", "success_vs_gamma.png"]
    curves = [
        pd.read_csv(Path(spec) / "eval.csv").assign(controller=name, run=run)
        for name, run, spec in expand_runs(controllers)
        if isinstance(spec, str) and (Path(spec) / "eval.csv").exists()
    ]
    if curves:
        stats.plot_learning_curves(
            pd.concat(curves, ignore_index=True), out / "learning_curves.png", title="deterministic evaluation during training"
        )
        written.append("learning_curves.png")
    return written


def add_train(sub: Any) -> None:

    tr = sub.add_parser(
        "train",
        help="train one policy shared by all robots behind the CBF filter (stable-baselines3)",
        description="Train PPO on a task with RobotSlotVecEnv; writes model.zip, config.json, normalization.npz, "
        "progress.csv, eval.csv (the deterministic evaluations during training), best/ (the run folder of the best "
        "of them) and TensorBoard logs (if installed) to --out; with --seeds, one such folder per seed.",
    )
    tr.add_argument("--task", default="gap", choices=["gap", "periodic", "source"], help="task (default gap)")
    tr.add_argument(
        "--algo",
        default="ppo",
        choices=["ppo"],
        help="algorithm: ppo. SAC is not offered here: SB3's SAC takes one gradient step per VecEnv step, which is "
        "640 robot transitions with the default 32 swarms, so it learns from a small fraction of its data; "
        "TrainConfig(algo='sac') remains for experiments",
    )
    tr.add_argument("--timesteps", type=int, default=15_000_000, help="robot-steps (default 15000000: the documented budget)")
    tr.add_argument(
        "--gamma",
        default="0.5:20",
        help="CBF gamma: a number, a range LOW:HIGH drawn log-uniformly per swarm episode (the policy sees it), "
        "or 'none' for no filter (default 0.5:20)",
    )
    tr.add_argument(
        "--intervention-penalty",
        type=float,
        default=None,
        help="subtract this times ||u_safe - u_nominal|| / action_scale from each robot's reward "
        f"(default: {_by_teacher('intervention_penalty')}; 0 with --gamma none)",
    )
    tr.add_argument(
        "--condition", "--cbf-condition", choices=["paper", "sampled"], default="sampled", help="CBF condition (default sampled)"
    )
    tr.add_argument("--case", type=int, choices=[1, 2, 3], default=1, help="the paper's swarm to train on (default 1)")
    tr.add_argument(
        "--reward",
        nargs="+",
        type=_reward_weight,
        default=None,
        metavar="KEY=VALUE",
        help="task reward weights over the training's defaults (RewardWeights fields, e.g. torn=0 fragmentation=0; "
        f"default: the task's own but {_by_teacher('reward')})",
    )
    tr.add_argument(
        "--discount",
        type=float,
        default=None,
        help=f"the RL discount factor, in (0, 1) (default: {_by_teacher('discount')}; not the CBF's gamma)",
    )
    tr.add_argument(
        "--residual",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="actions correct the base model (added to --residual-to's controller if both are set); default off",
    )
    _add_teacher_args(tr)
    tr.add_argument("--num-swarms", type=int, default=32, help="swarms simulated together (default 32 = 640 slots)")
    tr.add_argument("--seed", type=int, default=0, help="seed of one run (default 0)")
    tr.add_argument("--seeds", type=int, nargs="+", default=None, help="train one run per seed, in OUT/seedN (e.g. 0 1 2 3 4)")
    tr.add_argument("--eval-every", type=int, default=None, help="robot-steps between evaluations (default timesteps/5; 0: none)")
    tr.add_argument("--eval-episodes", type=int, default=4, help="episodes per gamma of each evaluation (default 4)")
    tr.add_argument("--max-episode-steps", type=int, default=None, help="episode length (default: gap 1000, others 500)")
    tr.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per slot (default 64)")
    tr.add_argument("--batch-size", type=int, default=8192, help="minibatch size (default 8192)")
    tr.add_argument("--torch-threads", type=int, default=1, help="torch threads (default 1: fastest on 2 cores)")
    tr.add_argument("--out", default=None, help="run folder (default runs/TASK-ALGO)")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.set_defaults(func=cmd_train)


def _by_teacher(name: str) -> str:
    """A TrainConfig default per controller corrected, for --help: "0.1 with --residual-to dock, 0.3 else"."""
    from swarm_env.train_config import RECIPES

    def show(v: Any) -> str:
        if isinstance(v, bool):
            return "on" if v else "off"
        if isinstance(v, dict):
            return " ".join(f"{k}={w:g}" for k, w in v.items())
        return f"{v:g}"

    return f"{show(RECIPES['dock'][name])} correcting dock, {show(RECIPES['convoy'][name])} correcting the convoy or nothing"


def _add_teacher_args(tr: Any) -> None:
    """``train``'s flags of the hand-written controller a policy starts as or corrects."""

    tr.add_argument(
        "--warm-start",
        choices=["convoy", "field", "dock", "none"],
        default=None,
        help="before PPO, clone a hand-written controller into the policy (its actions, and its returns into the critic): "
        "convoy (the field push gated to keep the neighbours; residual: the convoy+base baseline), "
        "field (one action unit along the field; residual: field+base), dock (needs --observe-situation) or none "
        "(default: the --residual-to "
        "controller, whose warm start fits the critic only; convoy with --residual-to none)",
    )
    tr.add_argument(
        "--residual-to",
        choices=["convoy", "field", "dock", "none"],
        default=None,
        help="train the policy as a correction to this hand-written controller: the robots get its action plus the "
        "policy's, in training and whenever the run is used (with --residual, on top of the base model); dock reads "
        "each robot's position (--observe-situation); none: the policy's action alone (default: dock on the gap task "
        "when --gamma reaches 0.4-3.5, where it docks, the convoy elsewhere; "
        "the flags below and --intervention-penalty, --discount and --reward default to the values for it)",
    )
    tr.add_argument(
        "--observe-situation",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="append each robot's position (relative to the gap's opening) and the swarm's clock to its observation "
        f"(default: {_by_teacher('observe_situation')})",
    )
    tr.add_argument(
        "--correction-scale",
        nargs="+",
        default=None,
        metavar="SCALE",
        help="with --residual-to: the robots get its action plus this times the policy's (in [-1, 1]), so the "
        "correction is at most this many action units per axis; or one MODE=SCALE per mode of a controller that "
        "has several (dock: dock=0.1 convoy=0.3, the scale where it docks and where it is the convoy) "
        f"(default: {_by_teacher('correction_scale')})",
    )
    tr.add_argument(
        "--penalty-beyond-teacher",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="with --residual-to and --intervention-penalty: penalize only the filter's change beyond what it makes "
        f"of the --residual-to controller's own action (one more filter solve per step; default: "
        f"{_by_teacher('penalty_beyond_teacher')})",
    )
    tr.add_argument(
        "--log-std-init",
        type=float,
        default=None,
        help="initial log standard deviation of PPO's exploration noise, in the policy's action units (before "
        f"--correction-scale; default: {_by_teacher('log_std_init')}, -3 with --algo sac)",
    )


def add_evaluate(sub: Any) -> None:
    ev = sub.add_parser(
        "evaluate",
        help="episode return, success and safety of controllers on a task, against gamma",
        description="Evaluate controllers (NAME=DIR for a training run or a folder of runs, base, base+cbf, random, "
        "field, field+base, convoy, convoy+base, dock, dock+base) over episodes from the same start states; writes "
        "evaluation.csv, "
        "evaluation.png, summary.csv/.md (IQM success with stratified-bootstrap 95 %% intervals, paired difference to base), "
        "success_vs_gamma.png and, for run folders with eval.csv, learning_curves.png.",
    )
    ev.add_argument(
        "--policy",
        nargs="+",
        default=["base", "random"],
        help="NAME=RUN_DIR (a run folder, a folder of seed*/ run folders: one run each, a quoted pattern such as "
        "'runs/gap-ppo/seed*/best': each match one run, or NAME=MODEL.zip), base "
        "(the paper's controller; behind the filter at each --gammas), random, field (full action along the field), "
        "field+base (that added to the base model), convoy, convoy+base (the push gated to keep the neighbours, "
        "alone and added to the base model), dock, dock+base (below gamma 3.5 through the gap in lanes and docked in "
        "a row behind the wall; it turns on the situation entries, position and clock, for every controller) "
        "(default: base random)",
    )
    ev.add_argument("--task", default=None, choices=["gap", "periodic", "source"], help="task (default: the run's, else gap)")
    ev.add_argument("--gammas", nargs="+", default=["5"], metavar="G", help="CBF gammas; 'none' = no filter (default 5)")
    ev.add_argument(
        "--condition",
        "--cbf-condition",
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
