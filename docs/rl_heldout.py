"""The gap controllers on start states no hand-written rule was tuned on (``python docs/make_rl.py
--measure-heldout``), and the lines docs/rl.md writes from their rows.

``dock``'s geometry was tuned by hand on the protocol's start states (start seed 100) and its giving way
on start seeds 200 to 1000; these episodes start from start seed 2000, so that its numbers, and those
of the trainings that correct it, are not read only on the states it was fitted to."""

from __future__ import annotations

import sys

import pandas as pd
from rl_measurements import GAMMAS, RL
from rl_runs import RUN_FOLDERS

#: The held-out protocol: start seed and episodes per gamma.
HELDOUT_SEED, HELDOUT_EPISODES = 2000, 60
#: The controllers: the trainings that correct dock (every run of each folder), dock, dock with the fixed row
#: the trainings before its row followed gamma correct (``dock-row7``), that one without giving way (as
#: ``ppo-push``'s runs correct it), and the two it is read against.
HELDOUT_RUNS = {name: RUN_FOLDERS[name] for name in ("ppo", "ppo-row7", "ppo-std2", "ppo-std1", "ppo-modes", "ppo-push")}
HELDOUT_NAMED = ("dock", "dock-row7", "dock-push", "convoy", "base")


def fixed_row_docks() -> dict:
    """dock as the runs trained before its row followed gamma correct it: 7 slots a side, docking from gamma 0.85
    (``dock-row7``), and that one without giving way (``dock-push``)."""
    from swarm_env.policies import DockPolicy

    return {
        "dock-row7": DockPolicy(slot_rate=None, gammas=(0.85, 3.5)),
        "dock-push": DockPolicy(slot_rate=None, gammas=(0.85, 3.5), give_way=None),
    }


def measure_heldout() -> None:
    """Evaluate HELDOUT_RUNS and HELDOUT_NAMED on HELDOUT_EPISODES episodes from HELDOUT_SEED."""
    sys.path.insert(0, str(RL.parents[2]))
    from swarm_env.evaluation.episodes import evaluate

    out = RL / "heldout"
    out.mkdir(parents=True, exist_ok=True)
    ctrls: dict = {name: str(RL / folder) for name, folder in HELDOUT_RUNS.items()}
    ctrls.update({"dock": "dock", **fixed_row_docks(), "convoy": "convoy", "base": "base"})
    assert tuple(ctrls)[len(HELDOUT_RUNS) :] == HELDOUT_NAMED
    df = evaluate(ctrls, task="gap", gammas=GAMMAS, episodes=HELDOUT_EPISODES, seed=HELDOUT_SEED, progress=True)
    df.to_csv(out / "evaluation.csv", index=False)
    print(f"wrote {out / 'evaluation.csv'}")


#: Where dock's giving way was chosen: start seeds of 20 episodes each at gamma 1.
TUNING_SEEDS = tuple(range(200, 1001, 100))


def measure_dock() -> None:
    """Dock with and without giving way at gamma 1 on TUNING_SEEDS, and the mean correction the dock trainings
    add to a queue robot's push (x < -1 m) at gamma 1 on the protocol's start states."""
    sys.path.insert(0, str(RL.parents[2]))
    from swarm_env.evaluation.episodes import evaluate
    from swarm_env.policies import DockPolicy

    out = RL / "heldout"
    out.mkdir(parents=True, exist_ok=True)
    frames = []
    for seed in TUNING_SEEDS:  # at gamma 1 dock's row has its 7 slots whether it follows gamma or not
        ctrls = {"dock": DockPolicy(), "dock-push": DockPolicy(give_way=None)}
        frames.append(evaluate(ctrls, task="gap", gammas=[1.0], episodes=20, seed=seed, progress=False).assign(seed=seed))
    pd.concat(frames, ignore_index=True).to_csv(out / "dock_tuning.csv", index=False)
    rows = [_queue_correction(c, folder) for c, folder in HELDOUT_RUNS.items() if c != "ppo-push"]
    pd.DataFrame([r for group in rows for r in group]).to_csv(out / "queue_correction.csv", index=False)
    print(f"wrote {out / 'dock_tuning.csv'}, {out / 'queue_correction.csv'}")


def _queue_correction(name: str, folder: str) -> list[dict]:
    """Each run's mean correction (x, y; action units) of the robots still 1 m or more before the wall, at gamma 1."""
    import numpy as np

    from swarm_env.config import SwarmConfig
    from swarm_env.evaluation.episodes import start_states
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.policies import RunPolicy
    from swarm_env.rollout import rollout
    from swarm_env.tasks.gap import GapTask

    config, task = SwarmConfig.resolve(1), GapTask(observe_situation=True)
    starts = start_states(config, task, episodes=20, seed=100)
    rows = []
    for run_dir in sorted((RL / folder).glob("seed*")):
        run, seen = RunPolicy(run_dir), []

        def act(obs, run=run, seen=seen):
            corr = run._plus.correction.scale_at(obs) * np.clip(run._correction(obs), -1.0, 1.0)
            seen.append(corr[obs[..., -3] < -1.0])
            return run._plus.teacher(obs) + corr

        pipe = SwarmPipeline(config, task, batch_size=20, gamma=np.full(20, 1.0), max_episode_steps=1000)
        obs, _ = pipe.reset(positions=starts)
        rollout(pipe, act, 1000, rewards=True, observe=True, obs=obs, until_done=False)
        c = np.concatenate(seen)
        rows.append({"controller": name, "run": run_dir.name, "dx": c[:, 0].mean(), "dy": c[:, 1].mean(), "samples": len(c)})
    return rows


def heldout_lines() -> list[str]:
    """The held-out table (mean and IQM success, fragmented, the filter's share per gamma) and the
    per-seed count of fragmented episodes at gamma 1, every number from the rows of ``measure_heldout``."""
    from scipy.stats import trim_mean

    df = pd.read_csv(RL / "heldout" / "evaluation.csv")
    g = df.groupby(["controller", "gamma"], sort=False)
    succ, frag, filt = g["success"].mean(), g["fragmented"].mean(), g["interventions"].mean()
    iqm = g["success"].apply(lambda s: trim_mean(s, 0.25))
    row7 = fixed_row_docks()["dock-row7"]
    head = " / ".join(f"{x:g}" for x in GAMMAS)
    lines = [
        f"{HELDOUT_EPISODES} episodes per gamma from start seed {HELDOUT_SEED} (`python docs/make_rl.py "
        f"--measure-heldout`); `dock-row7` is dock with the fixed row of {row7.slots} slots a side from gamma "
        f"{row7.gammas[0]:g} that the trainings before its row followed gamma correct, `dock-push` that one without "
        "its giving way, as "
        "`ppo-push`'s runs correct it; every run's episodes pooled:",
        "",
        f"| controller | mean success at gamma {head} | IQM | fragmented | filter changes | collisions |",
        "|---|---|---|---|---|---|",
    ]
    for c in pd.unique(df["controller"]):
        row = [" / ".join(fmt(s.get((c, x), float("nan"))) for x in GAMMAS) for s, fmt in (
            (succ, "{:.2f}".format), (iqm, "{:.2f}".format), (frag, "{:.0%}".format), (filt, "{:.2f}".format))]  # fmt: skip
        lines.append(f"| {c} | {' | '.join(row)} | {int(df[df['controller'] == c]['collisions'].sum())} |")
    at1 = df[df["gamma"] == 1.0]
    per_run = []
    for c in HELDOUT_RUNS:
        per = at1[at1["controller"] == c].groupby("run")["fragmented"].mean()
        if len(per):
            within = int((per <= 0.05 + 1e-9).sum())
            per_run.append(f"`{c}` " + ", ".join(f"{v:.0%}" for v in per.values) + f" ({within} of {len(per)} at most 5 %)")
    lines += ["", "* At gamma 1, episodes fragmented per seed (seeds 0-4): " + "; ".join(per_run) + "."]
    tuning = pd.read_csv(RL / "heldout" / "dock_tuning.csv")
    torn = tuning.groupby("controller")["fragmented"].sum()
    corr = pd.read_csv(RL / "heldout" / "queue_correction.csv").groupby("controller")[["dx", "dy"]].mean()
    lines += [
        f"* Where the giving way was chosen (start seeds {TUNING_SEEDS[0]}-{TUNING_SEEDS[-1]}, "
        f"{len(tuning) // 2} episodes at gamma 1; `python docs/make_rl.py --measure-dock`): dock fragments "
        f"{int(torn['dock'])} of them, {int(torn['dock-push'])} without giving way.",
        "* The correction the trainings add to a queue robot's push (1 m or more before the wall, gamma 1, the "
        "protocol's starts, mean over runs, action units along +x): "
        + ", ".join(f"`{c}` {row.dx:+.3f}" for c, row in corr.iterrows())
        + (
            ": with the wider noise the learned correction slows dock's queue more."
            if corr.loc["ppo-std1", "dx"] < corr.loc["ppo-std2", "dx"] - 0.01
            else "."
        ),
    ]
    return lines
