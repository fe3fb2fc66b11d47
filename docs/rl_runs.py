"""The PPO run groups of docs/rl.md: their folders, the training table, and what each group's robots act as
(docs/make_rl.py writes them into docs/rl.md)."""

from __future__ import annotations

import json

import pandas as pd
from rl_measurements import GAMMAS, RL

from swarm_env.policies.residual import format_scale

#: The PPO run groups (evaluation name: folder under docs/results/rl/, one seed per subfolder).
RUN_FOLDERS = {
    "ppo": "gap-ppo",
    "ppo-row7": "gap-ppo-row7",
    "ppo-std2": "gap-ppo-std2",
    "ppo-std1": "gap-ppo-std1",
    "ppo-modes": "gap-ppo-modes",
    "ppo-push": "gap-ppo-push",
    "ppo-local": "gap-ppo-local",
    "ppo-pen20": "gap-ppo-pen20",
    "ppo-pen0": "gap-ppo-pen0",
    "ppo-beyond": "gap-ppo-beyond",
    "ppo-backoff": "gap-ppo-backoff",
    "ppo-pen5": "gap-ppo-pen5",
    "ppo-rejoin": "gap-ppo-rejoin",
    "ppo-lowgamma": "gap-ppo-lowgamma",
    "ppo-gates": "gap-ppo-gates",
    "ppo-scale1": "gap-ppo-scale1",
    "ppo-convoy": "gap-ppo-convoy",
    "ppo-field": "gap-ppo-field",
    "ppo-cold": "gap-ppo-cold",
}


def run_folders() -> list[tuple[str, dict, pd.DataFrame, pd.DataFrame]]:
    out = []
    for label, name in RUN_FOLDERS.items():
        for folder in sorted((RL / name).iterdir()):
            if (folder / "config.json").exists():
                info = json.loads((folder / "config.json").read_text())
                prog, ev = pd.read_csv(folder / "progress.csv"), pd.read_csv(folder / "eval.csv")
                out.append((f"{label} {folder.name}", info, prog, ev))
    return out


def training_table(runs: list) -> list[str]:
    lines = [
        "| run | acts as | warm start | budget (robot-steps) | wall time | robot-steps/s | swarm episodes | collisions "
        "| worst min distance (m) | eval success at gamma 0.5 / 1 / 5 / 20: start, end |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, info, prog, ev in runs:
        ends = (ev["timesteps"].min(), ev["timesteps"].max())
        at = {t: ev[ev["timesteps"] == t].groupby("gamma")["success"].mean() for t in ends}
        start, final = (" / ".join(f"{m.get(g, float('nan')):.2f}" for g in GAMMAS) for m in at.values())
        warm = info.get("warm_start") or {}
        lines.append(
            f"| {name} | {_acts_as(info)} | {warm.get('teacher', 'none')} | {info['train']['timesteps']:,} "
            f"| {info['wall_time_s'] / 60:.1f} min "
            f"| {info['robot_steps_per_s']:,.0f} | {info['episodes']} | {int(prog['collisions'].sum())} "
            f"| {prog['min_distance'].min():.6f} | {start}; {final} |"
        )
    return lines


def _acts_as(info: dict) -> str:
    """What a run's robots receive: the policy's action, on what (``convoy + policy``, ``base + policy``), and the
    noise it explored with where it is not e^-1."""
    t = info["train"]
    parts = [t["residual_to"]] if t.get("residual_to") else []
    if parts == ["convoy"]:
        from swarm_env.policies.teachers import teacher_policy

        then = teacher_policy("convoy", (info.get("teacher") or {}).get("params") or {})  # as trained, and used so
        if then.rejoin_start is None:
            parts = ["convoy without rejoin or back-off"]
        elif then.backoff is None:
            parts = ["convoy without back-off"]
        elif then.clear_stop is None:
            parts = ["convoy without keeping clear"]
    elif parts == ["dock"]:
        from swarm_env.policies.teachers import teacher_policy

        then = teacher_policy("dock", (info.get("teacher") or {}).get("params") or {})  # as trained, and used so
        quals = ["without giving way"] if then.give_way is None else []
        quals += [f"with a fixed row from gamma {then.gammas[0]:g}"] if then.slot_rate is None else []
        parts = ["dock " + ", ".join(quals)] if quals else parts
    scale = t.get("correction_scale", 1.0) if parts else 1.0
    times = f"({format_scale(scale)}) x policy" if isinstance(scale, dict) else f"{scale:g} x policy"
    times = "policy" if scale == 1 else times
    acts = " + ".join(parts + (["base"] if t["residual"] else []) + [times])
    std = t.get("log_std_init", -1.0)
    return acts if std == -1.0 else f"{acts} (noise e^{std:g})"
