"""The gap controllers on start states no hand-written rule was tuned on (``python docs/make_rl.py
--measure-heldout``), and the lines docs/rl.md writes from their rows.

``dock``'s geometry was tuned by hand on the protocol's start states (start seed 100) and its giving way
on start seeds 200 to 1000; these episodes start from start seed 2000, so that its numbers, and those
of the trainings that correct it, are not read only on the states it was fitted to."""

from __future__ import annotations

import sys

import pandas as pd
from rl_measurements import GAMMAS, RL

#: The held-out protocol: start seed and episodes per gamma.
HELDOUT_SEED, HELDOUT_EPISODES = 2000, 60
#: The controllers: the trainings that correct dock (every run of each folder), dock with and without its
#: giving way, and the two it is read against.
HELDOUT_RUNS = {"ppo": "gap-ppo", "ppo-std1": "gap-ppo-std1", "ppo-push": "gap-ppo-push"}
HELDOUT_NAMED = ("dock", "dock-push", "convoy", "base")


def measure_heldout() -> None:
    """Evaluate HELDOUT_RUNS and HELDOUT_NAMED on HELDOUT_EPISODES episodes from HELDOUT_SEED."""
    sys.path.insert(0, str(RL.parents[2]))
    from swarm_env.evaluation.episodes import evaluate
    from swarm_env.policies import DockPolicy

    out = RL / "heldout"
    out.mkdir(parents=True, exist_ok=True)
    ctrls: dict = {name: str(RL / folder) for name, folder in HELDOUT_RUNS.items()}
    ctrls.update({"dock": "dock", "dock-push": DockPolicy(give_way=None), "convoy": "convoy", "base": "base"})
    df = evaluate(ctrls, task="gap", gammas=GAMMAS, episodes=HELDOUT_EPISODES, seed=HELDOUT_SEED, progress=True)
    df.to_csv(out / "evaluation.csv", index=False)
    print(f"wrote {out / 'evaluation.csv'}")


def heldout_lines() -> list[str]:
    """The held-out table (mean and IQM success, fragmented, the filter's share per gamma) and the
    per-seed count of fragmented episodes at gamma 1, every number from the rows of ``measure_heldout``."""
    from scipy.stats import trim_mean

    df = pd.read_csv(RL / "heldout" / "evaluation.csv")
    g = df.groupby(["controller", "gamma"], sort=False)
    succ, frag, filt = g["success"].mean(), g["fragmented"].mean(), g["interventions"].mean()
    iqm = g["success"].apply(lambda s: trim_mean(s, 0.25))
    head = " / ".join(f"{x:g}" for x in GAMMAS)
    lines = [
        f"{HELDOUT_EPISODES} episodes per gamma from start seed {HELDOUT_SEED} (`python docs/make_rl.py "
        "--measure-heldout`); `dock-push` is dock without its giving way, as `ppo-push`'s runs correct it; "
        "every run's episodes pooled:",
        "",
        f"| controller | mean success at gamma {head} | IQM | fragmented | filter changes | collisions |",
        "|---|---|---|---|---|---|",
    ]
    for c in pd.unique(df["controller"]):
        row = [" / ".join(fmt(s.get((c, x), float("nan"))) for x in GAMMAS) for s, fmt in (
            (succ, "{:.2f}".format), (iqm, "{:.2f}".format), (frag, "{:.0%}".format), (filt, "{:.2f}".format))]  # fmt: skip
        lines.append(f"| {c} | {' | '.join(row)} | {int(df[df['controller'] == c]['collisions'].sum())} |")
    at1 = df[df["gamma"] == 1.0]
    lines.append("")
    for c in HELDOUT_RUNS:
        per = at1[at1["controller"] == c].groupby("run")["fragmented"].mean()
        if len(per):
            lines.append(
                f"* `{c}` at gamma 1, episodes fragmented per seed: "
                + ", ".join(f"{r} {v:.0%}" for r, v in per.items())
                + f" ({int((per <= 0.05 + 1e-9).sum())} of {len(per)} seeds at most 5 %)."
            )
    return lines
