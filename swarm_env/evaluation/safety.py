"""Safety evaluation: adversarial policies against the CBF filter, checked at and between samples.

Five adversaries use the whole actuator box (|u_x|, |u_y| <= u_max):

* ``"field"``: full force along the field direction each robot observes;
* ``"bang_bang"``: a random corner of the box for every robot, every step;
* ``"implode"``: full force towards the swarm's centroid;
* ``"rush"``: full force towards the nearest other robot;
* ``"swap"``: every robot drives to the start position of its mirror image through the centroid,
  so pairs cross through each other.

"Full force towards d" is the box point u_max d / max(|d_x|, |d_y|). :func:`safety_run` steps a
batch of perturbed starts through the control pipeline and reports the smallest inter-robot
distance at the samples, between them (the exact zero-order-hold solution evaluated at
``substeps - 1`` interior instants of every period), and how many QPs were infeasible.

>>> from swarm_env import SwarmConfig
>>> from swarm_env.evaluation.safety import safety_run
>>> res = safety_run(SwarmConfig.paper_case(1), gamma=5.0, condition="sampled", adversary="implode", seeds=[0], steps=50)
>>> bool(res["min_sample"] >= 0.8 - 1e-8), res["infeasible"]
(True, 0)
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.core import SwarmCore, zoh_coefficients
from swarm_env.neighbours import nearest_neighbour
from swarm_env.rollout import StepRecord, rollout

__all__ = ["ADVERSARIES", "adversary_forces", "following", "safety_markdown", "safety_run", "safety_table"]

ADVERSARIES = ("field", "bang_bang", "implode", "rush", "swap")

Array = NDArray[np.float64]


def _full_force(direction: Array, u_max: float) -> Array:
    """The point of the box |u| <= u_max (per axis) in each direction (zero for a zero direction)."""
    scale = np.abs(direction).max(axis=-1, keepdims=True)
    out = np.zeros_like(direction)
    np.divide(direction * u_max, scale, out=out, where=scale > 1e-12)
    return out


def adversary_forces(name: str, core: SwarmCore, rng: np.random.Generator, targets: Array) -> Array:
    """Forces (batch, robots, 2) in newtons of adversary ``name`` at the core's state.

    ``targets`` are the ``"swap"`` adversary's destinations (the start positions mirrored through the centroid).
    """
    u_max = core.config.u_max
    if u_max is None:
        raise ValueError("the adversaries use the whole actuator box: set config.u_max")
    pos = core.positions
    if name == "field":
        return _full_force(core.field_direction(), u_max)
    if name == "bang_bang":
        return u_max * rng.choice([-1.0, 1.0], size=pos.shape)
    if name == "implode":
        return _full_force(pos.mean(axis=1, keepdims=True) - pos, u_max)
    if name == "rush":
        nearest = np.take_along_axis(pos, nearest_neighbour(pos)[1][..., None], axis=1)
        return _full_force(nearest - pos, u_max)
    if name == "swap":
        return _full_force(targets - pos, u_max)
    raise ValueError(f"adversary must be one of {ADVERSARIES}, got {name!r}")


def _min_pair_distance(pos: Array) -> Array:
    """Smallest inter-robot distance of each swarm, (batch,)."""
    return nearest_neighbour(pos)[0].min(axis=1)  # type: ignore[no-any-return]


def safety_run(
    config: SwarmConfig,
    gamma: float | None,
    condition: str,
    adversary: str,
    seeds: Sequence[int] = (0, 1, 2),
    steps: int = 300,
    substeps: int = 10,
    **filter_options: Any,
) -> dict[str, Any]:
    """Run ``adversary`` from one perturbed start per seed (one batch) behind the filter (``gamma=None``: no filter).

    Returns ``min_sample`` (smallest inter-robot distance at the samples), ``min_between`` (smallest
    at the ``substeps - 1`` interior instants of every period, from the exact zero-order-hold
    solution), ``infeasible`` (QPs solved through the relaxation), ``steps`` and ``swarms``.
    """
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import FieldTask

    if adversary not in ADVERSARIES:
        raise ValueError(f"adversary must be one of {ADVERSARIES}, got {adversary!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
    pipe = SwarmPipeline(
        config, FieldTask(), batch_size=len(seeds), gamma=gamma, condition=condition, filter_options=filter_options
    )
    starts = []
    for s in seeds:  # each seed draws the start its own single-swarm env would draw
        pipe.reset(seed=int(s), indices=[0])
        starts.append(pipe.core.positions[0].copy())
    pipe.reset(positions=np.stack(starts))
    core, cfg = pipe.core, pipe.config
    centre = core.positions.mean(axis=1, keepdims=True)
    targets = 2 * centre - core.positions
    rng = np.random.default_rng([int(s) for s in seeds])
    fractions = np.arange(1, substeps) / substeps
    coeffs = [zoh_coefficients(cfg.m, cfg.eta, f * cfg.T_c) for f in fractions]
    min_sample = _min_pair_distance(core.positions)
    min_between = np.full(len(seeds), np.inf)
    infeasible = 0
    start: list[Array] = []  # the state a step starts from: (positions, velocities)

    def act(_: Any) -> Array:
        start[:] = [core.positions.copy(), core.velocities.copy()]
        return adversary_forces(adversary, core, rng, targets) / pipe.action_scale

    def check(step: StepRecord) -> None:
        nonlocal min_sample, min_between, infeasible
        (x0, v0), tr = start, step.transition
        for _, c_v, c_u in coeffs:  # the exact solution between the samples
            min_between = np.minimum(min_between, _min_pair_distance(x0 + c_v * v0 + c_u * tr.u_applied))
        min_sample = np.minimum(min_sample, _min_pair_distance(core.positions))
        if tr.report is not None:
            infeasible += int((tr.report.status == 2).sum())

    rollout(pipe, act, steps, on_step=check)
    return {
        "min_sample": float(min_sample.min()),
        "min_between": float(min(min_between.min(), min_sample.min())),
        "infeasible": infeasible,
        "steps": steps,
        "swarms": len(seeds),
    }


def safety_table(
    cases: Iterable[int] = (1, 2, 3),
    gammas: Iterable[float | None] = (None, 0.5, 1.0, 5.0, 20.0, 100.0),
    conditions: Iterable[str] = ("paper", "sampled"),
    adversaries: Iterable[str] = ADVERSARIES,
    seeds: Sequence[int] = (0, 1, 2),
    steps: int = 300,
    progress: bool = True,
) -> Any:
    """:func:`safety_run` over a grid; a pandas DataFrame, one row per (case, gamma, condition, adversary).

    ``gamma=None`` rows are the adversaries without a filter (condition "none").
    """
    import pandas as pd

    grid = []
    for case, gamma, adversary in itertools.product(cases, gammas, adversaries):
        for condition in ["none"] if gamma is None else conditions:
            grid.append((case, gamma, condition, adversary))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(grid), desc="safety", unit="run")
    rows = []
    for case, gamma, condition, adversary in grid:
        cfg = SwarmConfig.paper_case(case)
        res = safety_run(cfg, gamma, "sampled" if condition == "none" else condition, adversary, seeds, steps)
        rows.append({"case": case, "eta": cfg.eta, "gamma": gamma, "condition": condition, "adversary": adversary, **res})
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return pd.DataFrame(rows)


def safety_markdown(df: Any, r_s: float = 0.8) -> str:
    """A Markdown table of :func:`safety_table`'s rows: per (case, gamma, adversary), for each condition,
    the margins min distance - r_s at the samples and between them (m; negative: closer than r_s)
    and the number of infeasible QPs."""
    conds = [c for c in ("none", "paper", "sampled") if c in set(df["condition"])]
    head = "| case (eta) | gamma | adversary | " + " | ".join(f"{c}: sample / between / infeasible" for c in conds) + " |"
    lines = [head, "|" + "---|" * (3 + len(conds))]
    for (case, gamma, adversary), g in df.groupby(["case", "gamma", "adversary"], dropna=False, sort=False):
        eta = g["eta"].iloc[0]
        cells = []
        for c in conds:
            row = g[g["condition"] == c]
            if row.empty:
                cells.append("")
            else:
                r = row.iloc[0]
                cells.append(f"{r.min_sample - r_s:+.1e} / {r.min_between - r_s:+.1e} / {int(r.infeasible)}")
        gtxt = "no filter" if gamma is None or gamma != gamma else f"{gamma:g}"
        lines.append(f"| {case} ({eta:g}) | {gtxt} | {adversary} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def following(
    config: SwarmConfig | int,
    gammas: Sequence[float],
    speeds: Sequence[float],
    condition: str = "sampled",
    steps: int = 5000,
    mean_over: int = 500,
) -> dict[str, Array]:
    """How closely a robot can follow another behind the filter: the price of safety in a queue.

    One swarm of two robots per (``gammas[k]``, ``speeds[k]``) pair, in open space: a leader driven
    along +x by the force that holds ``speeds[k]`` (m/s) against the damping, and a follower 1 m
    behind it pushing one action unit (``action_scale`` newtons) after it. Returns their mean
    ``distance`` and its ``distance_range`` (max - min), the mean ``follower_speed`` and
    ``leader_speed`` over the last ``mean_over`` of ``steps`` control periods, one entry per pair.
    Under ``condition="sampled"`` a follower settles at the leader's speed v at d = r_s + 2 v / gamma;
    under ``"paper"`` at r_s + 2 T_c eta v / (m gamma), while that is within r_v (docs/safety.md,
    "The price: following").
    """
    import dataclasses

    from swarm_env.control import check_condition
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import make_task

    check_condition(condition, "condition")
    g, v = np.asarray(gammas, dtype=np.float64), np.asarray(speeds, dtype=np.float64)
    if g.ndim != 1 or g.shape != v.shape or len(g) == 0:
        raise ValueError(f"gammas and speeds must be 1-D sequences of one equal length >= 1, got shapes {g.shape} and {v.shape}")
    if not (np.isfinite(g).all() and (g > 0).all()):
        raise ValueError(f"gammas must be finite numbers > 0, got {list(g)}")
    for name, value in (("steps", steps), ("mean_over", mean_over)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    if mean_over > steps:
        raise ValueError(f"mean_over must be <= steps = {steps}, got {mean_over}")
    base = SwarmConfig.resolve(config)
    limit = np.inf if base.u_max is None else base.u_max / base.eta
    if not (np.isfinite(v).all() and (v > 0).all() and (v < limit).all()):
        raise ValueError(f"speeds must be in (0, u_max / eta = {limit:g}) m/s, got {list(v)}")
    start = ((-60.0, 0.0), (-61.0, 0.0))  # far from the gap task's wall: only the pair's row binds
    cfg = dataclasses.replace(base, n_robots=2, initial_positions=start)
    pipe = SwarmPipeline(cfg, make_task("gap", cfg), batch_size=len(g), gamma=g, condition=condition, max_episode_steps=steps + 1)
    pipe.reset(positions=np.broadcast_to(np.array(start), (len(g), 2, 2)))
    actions = np.zeros((len(g), 2, 2))
    actions[:, 0, 0] = v * cfg.eta / pipe.action_scale  # a free robot settles at u / eta
    actions[:, 1, 0] = 1.0
    late = np.empty((mean_over, 3, len(g)))
    for k in range(steps):
        pipe.advance(actions)
        if k >= steps - mean_over:
            x, u = pipe.core.positions, pipe.core.velocities
            late[k - (steps - mean_over)] = (x[:, 0, 0] - x[:, 1, 0], u[:, 1, 0], u[:, 0, 0])
    d = late[:, 0]
    return {
        "distance": d.mean(axis=0),
        "distance_range": np.ptp(d, axis=0),
        "follower_speed": late[:, 1].mean(axis=0),
        "leader_speed": late[:, 2].mean(axis=0),
    }
