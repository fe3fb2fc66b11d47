"""Train MAPPO (BenchMARL) behind the CBF filter on the gap task, then evaluate it on fresh swarms.

Every robot is an agent of one group; MAPPO's critic sees the whole swarm, each robot's policy its own
observation (parameters shared). A BenchMARL frame is one step of one swarm. The default budget is a
smoke run for CI; a policy worth comparing needs some millions of frames.

    python examples/benchmarl_mappo.py --frames 4000 --out runs/benchmarl_mappo
"""

from __future__ import annotations

import argparse
import time


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=2000, help="swarm-steps to train for (default 2000: a smoke run)")
    p.add_argument("--frames-per-batch", type=int, default=1000, help="swarm-steps collected per iteration")
    p.add_argument("--swarms", type=int, default=4, help="swarms stepped together while collecting")
    p.add_argument("--episode-steps", type=int, default=100, help="control periods per episode")
    p.add_argument("--gamma", default="5", help="the CBF filter's gamma, or a range LOW:HIGH drawn per swarm episode (default 5)")
    p.add_argument("--residual", action="store_true", help="actions correct the base model (as swarm-env train --residual)")
    p.add_argument("--algorithm", default="mappo", help="mappo, ippo, masac, ... (swarm_env.benchmarl.ALGORITHMS)")
    p.add_argument("--train-iters", type=int, default=None, help="passes over each batch (default: BenchMARL's, 45 for MAPPO)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-swarms", type=int, default=8, help="fresh swarms of the final evaluation")
    p.add_argument("--out", default=None, help="BenchMARL's experiment folder (default: the current folder)")
    p.add_argument(
        "--evaluation",
        default=None,
        metavar="CSV",
        help="also run the RL evaluation protocol (docs/rl.md: gammas 0.5 1 5 20, 10 episodes from seed 100's start "
        "states, 1000 steps) and write its rows, with run=seed<N>, to this CSV",
    )
    args = p.parse_args(argv)
    if args.frames < 1 or args.frames_per_batch < 1 or args.swarms < 1 or args.episode_steps < 1:
        p.error("--frames, --frames-per-batch, --swarms and --episode-steps must be >= 1")
    return args


def main(argv: list[str] | None = None) -> dict[str, float]:
    args = parse(argv)
    from swarm_env.benchmarl import evaluate_policy, make_experiment
    gamma = args.gamma if ":" in args.gamma else float(args.gamma)  # a range "LOW:HIGH" is parsed by the task

    if args.out is not None:
        import os

        os.makedirs(args.out, exist_ok=True)
    experiment = make_experiment(
        "gap",
        args.algorithm,
        frames=args.frames,
        frames_per_batch=args.frames_per_batch,
        n_swarms=args.swarms,
        seed=args.seed,
        save_folder=args.out,
        evaluation_episodes=0,
        train_iters=args.train_iters,
        task_config={"max_steps": args.episode_steps, "gamma": gamma, "overrides": {"residual": args.residual}},
    )
    start = time.perf_counter()
    experiment.run()
    trained = time.perf_counter() - start
    result = evaluate_policy(experiment, n_swarms=args.eval_swarms, seed=args.seed + 1000)
    result["frames"] = float(experiment.total_frames)
    if args.evaluation is not None:
        from swarm_env.benchmarl import ExperimentPolicy
        from swarm_env.evaluation.episodes import evaluate

        df = evaluate({args.algorithm: ExperimentPolicy(experiment)}, task="gap", gammas=(0.5, 1.0, 5.0, 20.0),
                      episodes=10, seed=100)  # fmt: skip
        df["run"] = f"seed{args.seed}"
        df.to_csv(args.evaluation, index=False)
        print(f"wrote the evaluation to {args.evaluation}")
    print(f"{args.algorithm} on gap behind the filter (gamma={args.gamma}): {experiment.total_frames} frames in {trained:.0f} s")
    print(
        f"evaluation on {args.eval_swarms} fresh swarms: success {result['success']:.3f}, "
        f"collisions {result['collisions']:.0f}, cost {result['cost']:.0f}, return per robot {result['return']:.2f}"
    )
    return result


if __name__ == "__main__":
    main()
