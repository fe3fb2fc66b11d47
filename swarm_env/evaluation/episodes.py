"""Episode evaluation of controllers on a task (``swarm-env evaluate``): return, success, safety.

Every controller runs all its (gamma, episode) pairs as one batch of the control pipeline (one
gamma per swarm), and episode k starts from the same state for every controller and gamma (common
random numbers).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["EVALUATION_COLUMNS", "evaluate", "plot_evaluation"]

#: Columns of evaluation.csv, one row per (controller, gamma, episode).
EVALUATION_COLUMNS = [
    "controller",
    "gamma",
    "condition",
    "episode",
    "return",
    "success",
    "collisions",
    "min_distance",
    "interventions",
    "fragmented",
]


def _controller(spec: Any) -> tuple[str, Any]:
    """("base" | "random" | "policy", policy object or None)."""
    if spec in ("base", "base+cbf", "random"):  # base+cbf: the base model, filtered at the --gammas
        return ("base" if spec == "base+cbf" else spec), None
    if callable(spec):
        return "policy", spec
    from swarm_env.training import load_policy

    return "policy", load_policy(spec)


def evaluate(
    controllers: Mapping[str, Any],
    task: Any = None,
    gammas: Sequence[float | None] = (5.0,),
    condition: str | None = None,
    episodes: int = 5,
    seed: int = 0,
    max_episode_steps: int | None = None,
    progress: bool = False,
) -> Any:
    """Run every controller at every gamma for ``episodes`` episodes; a DataFrame of :data:`EVALUATION_COLUMNS`.

    ``controllers``: {name: spec}, a spec being ``"base"`` (the paper's controller), ``"random"``
    (uniform actions in [-1, 1]), a training run folder or ``.zip`` (trained policies run with their
    residual mode and normalization), or a callable from observations to actions. ``task``: a task
    name or object (default: a trained run's own task, else ``"gap"``). ``gamma=None`` runs without
    the filter (condition "none"). ``condition``: the filter's CBF condition for every controller;
    None (default) runs each trained policy under its own run's condition and the others under "sampled".
    """
    import pandas as pd

    from swarm_env.config import SwarmConfig
    from swarm_env.episodes import EpisodeStats
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import make_task
    from swarm_env.training import TASK_EPISODE_STEPS

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    if condition not in (None, "paper", "sampled"):
        raise ValueError(f"condition must be 'paper', 'sampled' or None (each run's own), got {condition!r}")
    resolved = {name: _controller(spec) for name, spec in controllers.items()}
    if not resolved:
        raise ValueError("controllers must not be empty")
    if task is None:  # the runs' own task: they must agree
        runs = {name: p for name, (kind, p) in resolved.items() if kind == "policy" and hasattr(p, "task")}
        specs = {name: p.task_spec for name, p in runs.items()}
        if len({repr(v) for v in specs.values()}) > 1:
            raise ValueError(f"the runs were trained on different tasks ({specs}); pass task= (--task) to compare them on one")
        task = next(iter(runs.values())).task() if runs else "gap"
    config = SwarmConfig.paper_case(1)
    task_obj = make_task(task, config)
    conditions = {
        name: condition or (getattr(p, "cbf_condition", None) if kind == "policy" else None) or "sampled"
        for name, (kind, p) in resolved.items()
    }
    steps = max_episode_steps or TASK_EPISODE_STEPS.get(task_obj.name, 500)
    rows = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(resolved) * len(gammas) * steps, desc="evaluate", unit="step")
    gammas = list(gammas)
    n_g = len(gammas)
    probe = SwarmPipeline(config, task_obj, batch_size=episodes)
    probe.reset(seed=seed)
    starts = probe.core.positions.copy()  # episode k starts here for every controller and gamma
    g_all = np.repeat(np.array([np.nan if g is None else float(g) for g in gammas]), episodes)
    for name, (kind, policy) in resolved.items():
        residual = bool(getattr(policy, "residual", False))
        # every gamma of this controller in one batch: swarm g * episodes + k is episode k at gamma g
        pipe = SwarmPipeline(
            config,
            task_obj,
            batch_size=n_g * episodes,
            gamma=None if np.isnan(g_all).all() else g_all,
            condition=conditions[name],
            residual=residual,
            max_episode_steps=steps,
        )
        obs, infos = pipe.reset(positions=np.tile(starts, (n_g, 1, 1)))
        stats = EpisodeStats(pipe.batch_size)
        stats.reset(None, infos.swarm["min_distance"])
        rng = np.random.default_rng([seed, 1])
        active = np.ones(pipe.batch_size, dtype=bool)
        for _ in range(steps):
            if kind == "base":
                actions = infos.robot["reference_action"]
            elif kind == "random":
                actions = rng.uniform(-1.0, 1.0, size=(pipe.batch_size, pipe.n_robots, 2))
            else:
                actions = np.asarray(policy(obs), dtype=np.float64)
            obs, rewards, term, trunc, infos = pipe.step(actions)
            stats.update(rewards, infos, active)
            active &= ~(term | trunc)
            if bar is not None:
                bar.update(n_g)
            if not active.any():
                break
        for gi, gamma in enumerate(gammas):
            for k in range(episodes):
                ep = stats.summary(gi * episodes + k)
                rows.append(
                    {
                        "controller": name,
                        "gamma": gamma,
                        "condition": conditions[name] if gamma is not None else "none",
                        "episode": k,
                        **{c: ep[c] for c in ("return", "success", "collisions", "min_distance", "interventions", "fragmented")},
                    }
                )
    if bar is not None:
        bar.close()
    df = pd.DataFrame(rows, columns=EVALUATION_COLUMNS)
    df.attrs["task"] = task_obj.name
    return df


def plot_evaluation(df: Any, path: str | Path | None = None, title: str | None = None) -> Any:
    """Success rate and return against gamma, one line per controller (mean over episodes, with the spread)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4))
    for name, g in df.groupby("controller", sort=False):
        gam = g["gamma"].astype(float).fillna(0.0)
        agg = (
            g.assign(gamma=gam)
            .groupby("gamma")
            .agg(success=("success", "mean"), s_std=("success", "std"), ret=("return", "mean"), r_std=("return", "std"))
        )
        x = agg.index.to_numpy()
        for ax, key, err in ((axes[0], "success", "s_std"), (axes[1], "ret", "r_std")):
            ax.errorbar(x, agg[key], yerr=agg[err].fillna(0.0), marker="o", capsize=3, label=str(name))
    for ax, label in ((axes[0], "success (fraction past the gap, connected)"), (axes[1], "episode return")):
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlabel("CBF gamma (0: no filter)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
