"""Episode evaluation of controllers on a task (``swarm-env evaluate``): return, success, safety.

Every controller runs all its (gamma, episode) pairs as one batch of the control pipeline (one
gamma per swarm), and episode k starts from the same state for every controller and gamma (common
random numbers).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.control import check_condition
from swarm_env.evaluation.results import finish_figure, series_style
from swarm_env.policies import Controller, ConvoyPolicy, DockPolicy, FieldPolicy, RandomPolicy, is_model_path, load_policies
from swarm_env.policies.sb3 import run_state
from swarm_env.rollout import EpisodeStats, StepRecord, controller_actions, rollout

__all__ = ["EVALUATION_COLUMNS", "evaluate", "evaluation_controllers", "plot_evaluation"]

#: Columns of evaluation.csv, one row per (controller, gamma, episode).
EVALUATION_COLUMNS = [
    "controller",
    "run",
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


def evaluation_controllers(controllers: Mapping[str, Any], seed: int = 0) -> list[Controller]:
    """The evaluated controllers: ``"base"`` (and ``"base+cbf"``, the same: the filter comes from
    ``gammas``), ``"random"`` (uniform actions, its own stream per seed), ``"field"`` (one action unit
    along the observed field direction), ``"field+base"`` (that, added to the base model),
    ``"convoy"`` and ``"convoy+base"`` (:class:`~swarm_env.policies.ConvoyPolicy`: the field push
    gated to keep the neighbours; alone, and added to the base model), ``"dock"`` and ``"dock+base"``
    (:class:`~swarm_env.policies.DockPolicy`: below gamma 3.5 it tears the swarm through the gap and
    docks it in a row behind the wall; it turns the situation entries on), a
    callable (with an optional ``residual`` attribute), or a saved model / run folder (loaded once,
    run with its residual mode and CBF condition)."""
    out = []
    for name, spec in controllers.items():
        if isinstance(spec, Controller):
            out.append(spec)
        elif isinstance(spec, str) and spec in ("base", "base+cbf"):
            out.append(Controller(str(name), "base"))
        elif isinstance(spec, str) and spec == "random":
            out.append(Controller(str(name), RandomPolicy([seed, 1])))
        elif isinstance(spec, str) and spec in ("field", "field+base"):
            out.append(Controller(str(name), FieldPolicy(), residual=spec == "field+base"))
        elif isinstance(spec, str) and spec in ("convoy", "convoy+base"):
            out.append(Controller(str(name), ConvoyPolicy(), residual=spec == "convoy+base"))
        elif isinstance(spec, str) and spec in ("dock", "dock+base"):
            out.append(Controller(str(name), DockPolicy(), residual=spec == "dock+base"))
        elif callable(spec) and not is_model_path(spec):  # a policy's own ``residual`` attribute says its mode
            out.append(Controller(str(name), spec, residual=bool(getattr(spec, "residual", False))))
        elif is_model_path(spec):
            out.append(Controller(str(name), spec))
        elif isinstance(spec, str | os.PathLike):
            raise FileNotFoundError(f"controller {name!r}: no run folder or model at {spec} (a run folder or a saved .zip)")
        else:
            raise TypeError(f"controller {name!r}: a spec is 'base', 'random', a callable or a run folder / .zip, got {spec!r}")
    if not out:
        raise ValueError("controllers must not be empty")
    return load_policies(out)


def observing_task(task: Any, policies: Sequence[Any]) -> Any:
    """``task``, or a copy of it that observes the control entries (gamma, condition) or the situation
    entries (position, clock) if one of ``policies`` reads them (its ``observe_control`` /
    ``observe_situation`` attribute): a policy gets what it reads on any task."""
    for block in ("observe_control", "observe_situation"):
        if any(getattr(p, block, False) for p in policies) and not getattr(task, block, False):
            task = copy.copy(task)
            setattr(task, block, True)
    return task


def _default_task(ctrls: list[Controller]) -> Any:
    """The runs' own task, if every trained policy was trained on the same one; else ``"gap"``."""
    runs = {c.name: c.policy for c in ctrls if hasattr(c.policy, "task_spec")}
    specs = {name: p.task_spec for name, p in runs.items()}
    flags = ("observe_control", "observe_situation")  # what a policy reads: observing_task gives each its own
    if len({repr({k: v for k, v in (s or {}).items() if k not in flags}) for s in specs.values()}) > 1:
        raise ValueError(f"the runs were trained on different tasks ({specs}); pass task= (--task) to compare them on one")
    return next(iter(runs.values())).task() if runs else "gap"


def _default_case(ctrls: list[Controller]) -> int:
    """The paper case the trained policies were trained on (they must agree); else Case 1."""
    cases = {c.name: int(c.policy.info.get("train", {}).get("case", 1)) for c in ctrls if hasattr(c.policy, "info")}
    if len(set(cases.values())) > 1:
        raise ValueError(f"the runs were trained on different swarms (paper cases {cases}); pass config= (--case) to pick one")
    return next(iter(cases.values()), 1)


def _seed_runs(name: str, spec: Any) -> list[Any]:
    """A folder of run sub-folders (``train --seeds`` writes ``seed0/``, ``seed1/``, ...) as its runs;
    any other spec as itself (a folder with a model.zip is loaded, and checked, as one run)."""
    if not (isinstance(spec, str | os.PathLike) and Path(spec).is_dir()) or (Path(spec) / "model.zip").exists():
        return [spec]
    if run_state(spec) == "unfinished":
        raise FileNotFoundError(
            f"controller {name!r}: {spec} is a training run that has not finished (no model.zip yet; "
            "its best/ so far is a run folder)"
        )
    states = {p: run_state(p) for p in sorted(Path(spec).iterdir()) if p.is_dir()}
    unfinished = [p.name for p, state in states.items() if state == "unfinished"]
    if unfinished:
        raise FileNotFoundError(
            f"controller {name!r}: in {spec}, {unfinished} have not finished training (no config.json or "
            "model.zip yet); evaluate the finished ones by name or wait"
        )
    runs = [str(p) for p, state in states.items() if state == "finished"]
    if not runs:
        raise FileNotFoundError(f"controller {name!r}: {spec} holds no run folder (model.zip) nor run sub-folders")
    return runs


def expand_runs(controllers: Mapping[str, Any]) -> list[tuple[str, str, Any]]:
    """(name, run, spec) per training run: a spec that is a list of run folders, or a folder whose
    sub-folders are run folders (``train --seeds`` writes ``seed0/``, ``seed1/``, ...), or a list
    of either, gives one entry per run under the same name; any other spec one entry with run ``"-"``."""
    out = []
    for name, spec in controllers.items():
        if isinstance(spec, list | tuple):
            runs = [run for s in spec for run in _seed_runs(str(name), s)]
            labels = [Path(p).name for p in runs]
            if len(set(labels)) < len(labels):  # e.g. seed0/best, seed1/best: named below their common folder
                root = os.path.commonpath([os.path.dirname(os.path.abspath(p)) for p in runs])
                labels = [Path(os.path.relpath(os.path.abspath(p), root)).as_posix() for p in runs]
            if len(set(labels)) < len(labels):
                raise ValueError(f"controller {name!r}: the same run folder is given twice in {list(spec)!r}")
            out += [(str(name), label, p) for label, p in zip(labels, runs, strict=True)]
        else:
            runs = _seed_runs(str(name), spec)
            out += [(str(name), "-", spec)] if runs == [spec] else [(str(name), Path(p).name, p) for p in runs]
    return out


def _rows(name: str, stats: EpisodeStats, gammas: list[float | None], episodes: int, condition: str) -> list[dict[str, Any]]:
    rows = []
    for gi, gamma in enumerate(gammas):
        for k in range(episodes):
            ep = stats.summary(gi * episodes + k)
            rows.append(
                {
                    "controller": name,
                    "gamma": gamma,
                    "condition": condition if gamma is not None else "none",
                    "episode": k,
                    **{c: ep[c] for c in ("return", "success", "collisions", "min_distance", "interventions", "fragmented")},
                }
            )
    return rows


def evaluate(
    controllers: Mapping[str, Any],
    task: Any = None,
    gammas: Sequence[float | None] = (5.0,),
    condition: str | None = None,
    episodes: int = 5,
    seed: int = 0,
    max_episode_steps: int | None = None,
    progress: bool = False,
    config: SwarmConfig | int | None = None,
    done: Any = None,
    on_result: Any = None,
) -> Any:
    """Run every controller at every gamma for ``episodes`` episodes; a DataFrame of :data:`EVALUATION_COLUMNS`.

    ``controllers``: {name: spec}, a spec being ``"base"`` (the paper's controller), ``"random"``
    (uniform actions in [-1, 1]), ``"field"`` / ``"field+base"`` (see :func:`evaluation_controllers`),
    a training run folder or ``.zip`` (trained policies run with their residual mode and
    normalization), several run folders (a list, or a folder of ``seed*/`` runs: one ``run`` each in
    the result), a callable from observations (swarms, robots, obs_dim) to actions (swarms, robots, 2)
    with an optional ``residual`` attribute, or a :class:`~swarm_env.policies.Controller`.
    ``task``: a task name or object (default: a trained run's
    own task, else ``"gap"``). ``gamma=None`` runs without the filter (condition "none").
    ``condition``: the filter's CBF condition for every controller; None (default) runs each
    trained policy under its own run's condition and the others under "sampled". ``config``: the
    swarm (a :class:`~swarm_env.SwarmConfig` or paper case; default: the trained runs' own case, else Case 1).
    ``done``: rows of an earlier call with the same arguments; a (controller, run) they hold whole is taken from
    them, not run again. ``on_result``: called with each (controller, run)'s new rows as they finish (to save them)."""
    import pandas as pd

    from swarm_env.tasks import TASK_EPISODE_STEPS, make_task

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    if condition is not None:
        check_condition(condition, "condition (None: each run's own)")
    entries = expand_runs(controllers)
    ctrls = evaluation_controllers({str(i): spec for i, (_, _, spec) in enumerate(entries)}, seed)  # unique keys
    labels = [(n, r) for n, r, _ in entries]
    ctrls = [dataclasses.replace(c, name=n) for c, (n, _) in zip(ctrls, labels, strict=True)]
    config = SwarmConfig.resolve(_default_case(ctrls) if config is None else config)
    task_obj = make_task(_default_task(ctrls) if task is None else task, config)
    for c in ctrls:  # a policy evaluated on a task it was not trained on: allowed, but said
        trained = getattr(c.policy, "task_spec", None)
        if trained and trained.get("name") != task_obj.name:
            warnings.warn(
                f"controller {c.name!r} was trained on the {trained.get('name')!r} task and is evaluated on {task_obj.name!r}",
                stacklevel=2,
            )
    task_obj = observing_task(task_obj, [c.policy for c in ctrls])
    for c in ctrls:
        if getattr(c.policy, "task_name", task_obj.name) != task_obj.name:
            raise ValueError(f"controller {c.name!r} is built for the {c.policy.task_name!r} task, not {task_obj.name!r}")
    steps = max_episode_steps or TASK_EPISODE_STEPS.get(task_obj.name, 500)
    gammas = list(gammas)
    starts = start_states(config, task_obj, episodes, seed)  # episode k starts here for every controller and gamma
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(ctrls) * len(gammas) * steps, desc="evaluate", unit="step")
    kept = _whole_runs(done, len(gammas) * episodes, on_result)
    frames = []
    for c, (_, run) in zip(ctrls, labels, strict=True):
        frame = kept.get((c.name, run))
        if frame is None:
            cond = condition or c.condition or "sampled"
            stats = _run_episodes(c, config, task_obj, gammas, cond, starts, steps, bar)
            frame = pd.DataFrame([{**row, "run": run} for row in _rows(c.name, stats, gammas, episodes, cond)])
            if on_result is not None:
                on_result(frame[EVALUATION_COLUMNS])
        elif bar is not None:
            bar.update(len(gammas) * steps)
        frames.append(frame)
    if bar is not None:
        bar.close()
    df = pd.concat(frames, ignore_index=True)[EVALUATION_COLUMNS] if frames else pd.DataFrame(columns=EVALUATION_COLUMNS)
    df.attrs["task"] = task_obj.name
    return df


def _whole_runs(done: Any, n_rows: int, on_result: Any = None) -> dict[tuple[str, str], Any]:
    """The (controller, run) groups of ``done`` that hold all ``n_rows`` rows of a finished evaluation (the
    resume hooks, ``done`` and ``on_result``, checked)."""
    import pandas as pd

    if on_result is not None and not callable(on_result):
        raise TypeError(f"on_result must be a callable taking a DataFrame, or None, got {on_result!r}")
    if done is not None and not isinstance(done, pd.DataFrame):
        raise TypeError(f"done must be a DataFrame of an earlier evaluate()'s rows or None, got {type(done).__name__}")
    if done is None or len(done) == 0:
        return {}
    if missing := sorted(set(EVALUATION_COLUMNS) - set(done.columns)):
        raise ValueError(f"done lacks the evaluation columns {missing}")
    groups = done.groupby(["controller", "run"], sort=False, dropna=False)
    return {(str(c), str(r)): g[EVALUATION_COLUMNS].reset_index(drop=True) for (c, r), g in groups if len(g) == n_rows}


def start_states(config: SwarmConfig, task: Any, episodes: int, seed: int) -> Any:
    """The start positions (episodes, robots, 2) :func:`evaluate` gives episode k of every controller and
    gamma: the task's reset of a batch of ``episodes`` swarms with ``seed``."""
    from swarm_env.pipeline import SwarmPipeline

    probe = SwarmPipeline(config, task, batch_size=episodes)
    probe.reset(seed=seed)
    return probe.core.positions.copy()


def _run_episodes(
    c: Controller, config: SwarmConfig, task: Any, gammas: list[float | None], condition: str, starts: Any, steps: int, bar: Any
) -> EpisodeStats:
    """Controller ``c``'s episodes at every gamma as one batch (swarm g * episodes + k is episode k at
    gamma g, starting from ``starts[k]``); their statistics."""
    from swarm_env.pipeline import SwarmPipeline

    episodes = len(starts)
    g_all = np.repeat(np.array([np.nan if g is None else float(g) for g in gammas]), episodes)
    pipe = SwarmPipeline(
        config,
        task,
        batch_size=len(g_all),
        gamma=None if np.isnan(g_all).all() else g_all,
        condition=condition,
        residual=c.residual or c.policy == "base",
        max_episode_steps=steps,
    )
    obs, infos = pipe.reset(positions=np.tile(starts, (len(gammas), 1, 1)))
    stats = EpisodeStats(pipe.batch_size)
    stats.reset(None, infos.swarm["min_distance"])
    act = controller_actions([c] * pipe.batch_size, pipe.n_robots)

    def record(step: StepRecord) -> None:
        assert step.rewards is not None  # rollout(..., rewards=True)
        stats.update(step.rewards, step.infos, step.active)
        if bar is not None:
            bar.update(len(gammas))

    rollout(pipe, act, steps, rewards=True, observe=act.needs_observations, obs=obs, on_step=record, until_done=True)
    return stats


def plot_evaluation(df: Any, path: str | Path | None = None, title: str | None = None) -> Any:
    """Success rate and return against gamma, one line per controller (mean over episodes, with the spread)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4))
    for i, (name, g) in enumerate(df.groupby("controller", sort=False)):
        gam = g["gamma"].astype(float).fillna(0.0)
        agg = (
            g.assign(gamma=gam)
            .groupby("gamma")
            .agg(success=("success", "mean"), s_std=("success", "std"), ret=("return", "mean"), r_std=("return", "std"))
        )
        x = agg.index.to_numpy()
        for ax, key, err in ((axes[0], "success", "s_std"), (axes[1], "ret", "r_std")):
            ax.errorbar(x, agg[key], yerr=agg[err].fillna(0.0), capsize=3, label=str(name), **series_style(i))
    for ax, label in ((axes[0], "success (fraction past the gap, connected)"), (axes[1], "episode return")):
        ax.set_xscale("symlog", linthresh=0.1)
        ticks = sorted({float(g) for g in df["gamma"].astype(float).fillna(0.0)})
        ax.set_xticks(ticks, ["no filter" if t == 0 else f"{t:g}" for t in ticks])
        ax.set_xlabel("CBF gamma")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return finish_figure(fig, path, title)
