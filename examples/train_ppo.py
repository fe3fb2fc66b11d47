"""Train PPO behind the CBF filter on the gap task, then evaluate it against the base model (CleanRL style).

Reads top to bottom: the arguments (a dataclass; its field docstrings are the --help), the
environment (one batched pipeline whose slots are the robots of `num_swarms` swarms), the model,
the training loop with episode statistics, the evaluation. The rest is `swarm-env train`'s defaults:
the policy is a correction to the hand-written controller picked for the gamma it trains at
(`TrainConfig.residual_to`): at this example's gamma 5 the convoy; a gamma range that reaches 0.4-3.5
(e.g. `swarm-env train`'s 0.5:20) picks dock, which also reads each robot's position.

    python examples/train_ppo.py --timesteps 300000 --out runs/example
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass

import numpy as np


@dataclass
class Args:
    timesteps: int = 300_000
    """robot-steps to train for (every robot of every swarm counts)"""
    num_swarms: int = 8
    """swarms stepped together (8 x 20 robots = 160 slots)"""
    gamma: float = 5.0
    """CBF parameter of the filter every action goes through"""
    residual: bool = False
    """actions also correct the paper's base model (on top of the controller the default training corrects)"""
    episode_steps: int = 1000
    """control periods per episode (20 s)"""
    seed: int = 0
    """seed of the environment and of PPO"""
    eval_episodes: int = 5
    """episodes of the final evaluation"""
    out: str = "runs/example"
    """run folder (model.zip, config.json, progress.csv, normalization.npz)"""


def parse(argv: list[str] | None) -> Args:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(Args):
        kind = type(f.default)
        if kind is bool:
            p.add_argument(f"--{f.name.replace('_', '-')}", action="store_true", help=f"(default {f.default})")
        else:
            p.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default, help=f"(default {f.default})")
    return Args(**vars(p.parse_args(argv)))


def main(argv: list[str] | None = None) -> dict[str, float]:
    args = parse(argv)
    from swarm_env.evaluation.episodes import evaluate
    from swarm_env.training import TrainConfig, train

    start = time.perf_counter()
    run = train(
        TrainConfig(
            task="gap",
            algo="ppo",
            timesteps=args.timesteps,
            gamma=args.gamma,
            residual=args.residual,
            num_swarms=args.num_swarms,
            seed=args.seed,
            out=args.out,
            max_episode_steps=args.episode_steps,
            progress=True,
        )
    )
    print(f"trained in {time.perf_counter() - start:.0f} s -> {run}")
    df = evaluate({"ppo": str(run), "base": "base"}, gammas=[args.gamma], episodes=args.eval_episodes, seed=100)
    summary = df.groupby("controller")[["return", "success", "collisions"]].mean()
    print(summary.to_string(float_format=lambda v: f"{v:.3g}"))
    return {f"{name} {k}": float(v) for name, row in summary.iterrows() for k, v in row.items()} | {
        "collisions": float(np.sum(df["collisions"]))
    }


if __name__ == "__main__":
    main()
