"""The SB3 callbacks of :func:`swarm_env.training.train`: ``progress.csv`` (one row per finished swarm
episode, and the TensorBoard scalars) and ``eval.csv`` (the deterministic evaluation at fixed
intervals, which also picks the ``best/`` checkpoint)."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.policies.sb3 import LivePolicy

__all__ = ["EVAL_SEED", "PROGRESS_COLUMNS", "evaluator", "progress_logger"]

#: Columns of progress.csv, one row per finished swarm episode.
PROGRESS_COLUMNS = [
    "timesteps",
    "episode",
    "return",
    "length",
    "success",
    "collisions",
    "interventions",
    "min_distance",
    "fragmented",
    "gamma",
    "wall_s",
]


def progress_logger(cfg: Any, env: Any, path: Path, t0: float) -> Any:
    """An SB3 callback writing one progress.csv row per finished swarm episode (and the TensorBoard scalars)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ProgressLogger(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.episode = 0
            self.recent: list[dict[str, Any]] = []
            self.bar: Any = None
            self.fh: Any = None
            self.writer: Any = None

        def _on_training_start(self) -> None:
            self.fh = open(path, "w", newline="")
            self.writer = csv.DictWriter(self.fh, fieldnames=PROGRESS_COLUMNS)
            self.writer.writeheader()
            if cfg.progress:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=cfg.timesteps, unit="robot-step", unit_scale=True, desc=f"train {cfg.task} {cfg.algo}")

        def _on_step(self) -> bool:
            if self.bar is not None:  # SB3 finishes its last rollout past the budget: the bar stops at its total
                self.bar.update(max(0, min(env.num_envs, self.bar.total - self.bar.n)))
            for k, info in enumerate(self.locals["infos"]):
                ep = info.get("swarm_episode")
                if ep is None or k % env.n_robots:
                    continue
                self.episode += 1
                row = {"timesteps": self.num_timesteps, "episode": self.episode, **{c: ep[c] for c in PROGRESS_COLUMNS[2:9]}}
                row["gamma"] = round(ep["gamma"], 4)  # NaN without the filter
                row["wall_s"] = round(time.perf_counter() - t0, 2)
                self.writer.writerow(row)
                self.fh.flush()
                for key in ("return", "success", "collisions", "interventions", "min_distance"):
                    self.logger.record(f"swarm/{key}", float(ep[key]))
                self.recent = ([*self.recent, ep])[-10:]
                if self.bar is not None:  # the mean of the last (up to) 10 episodes, as the final summary line
                    mean = {key: float(np.mean([e[key] for e in self.recent])) for key in ("return", "success")}
                    coll = sum(int(e["collisions"]) for e in self.recent)
                    self.bar.set_postfix(ret10=f"{mean['return']:.1f}", success10=f"{mean['success']:.2f}", coll10=coll)
            return True

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()
            if self.fh is not None:
                self.fh.close()

    return ProgressLogger()


#: Seed of the evaluation's start states (distinct from every training seed's stream).
EVAL_SEED = 10_000


def evaluator(cfg: Any, venv: Any, steps: int, path: Path, task: Any, on_best: Any) -> Any:
    """An SB3 callback running the deterministic evaluation every ``eval_every`` robot-steps and at
    the end, appending its rows (with ``timesteps``) to ``eval.csv``, and calling ``on_best(score)``
    when an evaluation's mean success beats every earlier one's."""
    from stable_baselines3.common.callbacks import BaseCallback

    from swarm_env.evaluation.episodes import evaluate

    every = cfg.timesteps // 5 if cfg.eval_every is None else cfg.eval_every

    class Evaluator(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = every
            self.done_at = -1
            self.best = -math.inf

        def run(self) -> None:
            if self.num_timesteps == self.done_at:
                return
            live: Any = LivePolicy(self.model, venv, cfg.residual)
            if cfg.residual_to is not None:
                from swarm_env.policies.residual import PlusTeacher

                live = PlusTeacher(live, cfg.residual_to, cfg.correction_scale)
            df = evaluate({cfg.algo: live}, task=task, gammas=cfg.eval_gammas, condition=cfg.condition,
                          episodes=cfg.eval_episodes, seed=EVAL_SEED, max_episode_steps=steps, config=cfg.case)  # fmt: skip
            df.insert(0, "timesteps", self.num_timesteps)
            df.to_csv(path, mode="a", header=not path.exists(), index=False)
            self.done_at = self.num_timesteps
            if float(df["success"].mean()) > self.best:
                self.best = float(df["success"].mean())
                on_best(self.best)

        def _on_training_start(self) -> None:
            if every:  # where the learning starts from (the warm start's teacher, or a zero residual)
                self.run()

        def _on_step(self) -> bool:
            if every and self.next <= self.num_timesteps < cfg.timesteps:  # the last one is the end's
                self.run()
                self.next += every
            return True

        def _on_training_end(self) -> None:
            if every:
                self.run()

    return Evaluator()
