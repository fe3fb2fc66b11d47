"""Write docs/rl.md from the committed RL results (no training; tests/test_docs.py checks it is current).

The results come from (run at the commit that made them; two trainings at a time on the 2 cores):

    swarm-env train --task gap --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo     # the defaults: 15M robot-steps
    # (two calls side by side, --seeds 0 2 4 and --seeds 1 3, into that folder)
    # the same correcting dock before its row followed gamma (its runs keep that dock: 7 slots a side, docking
    # from gamma 0.85): the defaults at 6b7f16d, which no flag brings back now (trained at c4a1bf4 as
    # --log-std-init -1.5, as two calls side by side, --seeds 0 2 4 and --seeds 1 3; best/ not kept):
    git checkout 6b7f16d && swarm-env train --task gap --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-row7
    # the same exploring with noise e^-2 of the correction's bound (the default at 7401c00, where seeds 2-4 trained;
    # seeds 0 and 1 at 9a5dd64 as TrainConfig(log_std_init=-2); each seed as --seed N into another folder, two at
    # a time; best/ not kept):
    swarm-env train --task gap --log-std-init -2 --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-std2
    # that one with the correction bounded per mode of dock (at de7eb7e, two calls side by side, --seeds 0 2 4 and
    # 1 3; best/ not kept):
    swarm-env train --task gap --log-std-init -2 --correction-scale dock=0.1 convoy=0.3 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-modes
    # with e^-1 (trained at 9a5dd64, the default then; each seed as --seed N into another folder, two at a time;
    # best/ not kept):
    swarm-env train --task gap --log-std-init -1 --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-std1
    # that one before dock gave way in the queue (its runs keep that dock): the defaults at 6137519, which no flag
    # brings back now (trained before 1bd731d as --seed N with those flags written out: --residual-to dock
    # --observe-situation --reward torn=0 fragmentation=0 isolation=0 cohesion=0 --discount 0.999
    # --correction-scale 0.1 --penalty-beyond-teacher --intervention-penalty 100; seeds 0-3 two at a time, seed 4
    # alone; best/ not kept):
    git checkout 6137519 && swarm-env train --task gap --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-push
    # the defaults before, correcting the convoy on the local observation (--residual-to convoy brings back all of
    # them; trained as --intervention-penalty 50 before that was the default; seeds 0 and 1 in another folder; best/
    # not kept), and the ablations of that training:
    swarm-env train --task gap --residual-to convoy --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-local
    # with an intervention penalty of 20, the default before (seeds 0 and 1 as gap-ppo-clear; best/ not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 20 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-pen20
    # and without it (seeds 0 and 1 in another folder; best/ not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 0 --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-pen0
    # penalty 100 on the filter's change beyond the convoy's own only (each seed as --seed N into another folder; best/ not kept):
    swarm-env train --task gap --residual-to convoy --penalty-beyond-teacher --intervention-penalty 100 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-beyond
    # penalty 20 before the convoy kept clear of its neighbours (trained at aa80686, the convoy as at eca78e7:
    # seeds 1-4 into gap-ppo-pen20, seed 0 as TrainConfig(intervention_penalty=20) in another folder; then the
    # defaults' gap-ppo-local, at 086f6bc; their best/ not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 20 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-backoff
    # that one with an intervention penalty of 5 (at aa80686; their best/ not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 5 --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-pen5
    # that one before the convoy's back-off (committed at 5186428; their best/ checkpoints not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 5 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-rejoin
    # that one on gamma 0.5:2 only (never seeing gamma 5 or 20; seed 0 trained as TrainConfig(gamma="0.5:2")):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 5 --gamma 0.5:2 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-lowgamma
    # the same before the convoy's rejoin gate and back-off (trained at 3736a68; their best/ checkpoints not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 5 --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-gates
    # the correction unbounded (trained at 1004053, when it was the default; their best/ checkpoints not kept):
    swarm-env train --task gap --residual-to convoy --intervention-penalty 5 --correction-scale 1 --seeds 0 1 2 3 4 \\
        --out docs/results/rl/gap-ppo-scale1
    # older defaults, at b921860 (intervention penalty 0.5, no torn term):
    swarm-env train --task gap --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-convoy
    # the earlier defaults, at a0d4ae2 (a clone of field+base, residual on the base model, team 0.5):
    swarm-env train --task gap --seeds 0 1 2 3 4 --out docs/results/rl/gap-ppo-field
    swarm-env train --task gap --seeds 0 1 2 --warm-start none --out docs/results/rl/gap-ppo-cold
    swarm-env evaluate --policy ppo=docs/results/rl/gap-ppo 'ppo-best=docs/results/rl/gap-ppo/seed*/best' \\
        ppo-row7=docs/results/rl/gap-ppo-row7 ppo-std2=docs/results/rl/gap-ppo-std2 \\
        ppo-std1=docs/results/rl/gap-ppo-std1 \\
        ppo-modes=docs/results/rl/gap-ppo-modes ppo-push=docs/results/rl/gap-ppo-push \\
        ppo-local=docs/results/rl/gap-ppo-local \\
        ppo-pen20=docs/results/rl/gap-ppo-pen20 ppo-pen0=docs/results/rl/gap-ppo-pen0 \\
        ppo-beyond=docs/results/rl/gap-ppo-beyond \\
        ppo-backoff=docs/results/rl/gap-ppo-backoff \\
        ppo-pen5=docs/results/rl/gap-ppo-pen5 ppo-rejoin=docs/results/rl/gap-ppo-rejoin \\
        ppo-lowgamma=docs/results/rl/gap-ppo-lowgamma ppo-gates=docs/results/rl/gap-ppo-gates \\
        ppo-scale1=docs/results/rl/gap-ppo-scale1 \\
        ppo-convoy=docs/results/rl/gap-ppo-convoy \\
        ppo-field=docs/results/rl/gap-ppo-field ppo-cold=docs/results/rl/gap-ppo-cold \\
        base field field+base convoy convoy+base dock random --task gap --gammas 0.5 1 5 20 --episodes 20 --seed 100 \\
        --out docs/results/rl/evaluation

    for a in mappo ippo; do for s in 0 1 2; do
        python examples/benchmarl_mappo.py --algorithm $a --seed $s --frames 250000 --episode-steps 1000 \
            --train-iters 4 --gamma 0.5:20 --residual --out runs/$a-$s \
            --evaluation docs/results/rl/benchmarl/$a-seed$s.csv
    done; done

    python docs/make_rl.py --measure-push   # base model + alpha x field, into docs/results/rl/push/
    python docs/make_rl.py --measure-horizon   # episodes of 500 / 1000 / 2000 steps and the crossing speeds, into
                                               # docs/results/rl/horizon/
    python docs/make_rl.py --measure-ceiling   # following, laid-out formations, the paper's condition and the
                                               # privileged references, into docs/results/rl/ceiling/
    python docs/make_rl.py --measure-heldout   # the dock trainings, dock, convoy and base on start states no rule
                                               # was tuned on, into docs/results/rl/heldout/
    python docs/make_rl.py --measure-dock   # dock with and without giving way where it was chosen, and the
                                            # trainings' queue correction, into docs/results/rl/heldout/
    python docs/make_rl.py

(The learning curves are the evaluate command's own output in docs/results/rl/evaluation; the table of
every controller is computed here from its evaluation.csv and the BenchMARL runs' rows, which share
its start states: their 10 episodes are the first 10 of its 20.)
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
from rl_ceiling import ceiling_lines, dock_slots, measure_ceiling, target_lines
from rl_heldout import heldout_lines, measure_dock, measure_heldout
from rl_measurements import GAMMAS, RL, crossing_lines, horizon_lines, measure_horizon, measure_push, push_table
from rl_runs import run_folders, training_table
from rl_targets import done_when, hand_written_targets

DOCS = Path(__file__).resolve().parent


def _results_table(summary: pd.DataFrame, ev: pd.DataFrame) -> list[str]:
    """One row per (controller, gamma): the summary's IQM, mean and paired difference (``stats.markdown_table``)
    and what the filter did: the share of inputs it changed, episodes fragmented, collisions, worst distance."""
    from swarm_env.evaluation import stats

    table = stats.markdown_table(summary).rstrip().split("\n")
    agg = ev.groupby(["controller", "gamma"]).agg(
        interventions=("interventions", "mean"),
        fragmented=("fragmented", "mean"),
        collisions=("collisions", "sum"),
        min_distance=("min_distance", "min"),
    )
    lines = [
        table[0] + " filter changes (share of inputs) | episodes fragmented | collisions | worst min distance (m) |",
        table[1] + " ---: | ---: | ---: | ---: |",
    ]
    for line, r in zip(table[2:], summary.itertuples(index=False), strict=True):
        a = agg.loc[(r.controller, r.gamma)]
        lines.append(f"{line} {a.interventions:.2f} | {a.fragmented:.0%} | {int(a.collisions)} | {a.min_distance:.4f} |")
    return lines


def _value_samples(runs: list, group: str) -> str:
    """The range over ``group``'s runs of the states its warm start fitted the critic on (config.json)."""
    n = [i["warm_start"]["value_samples"] for name, i, _, _ in runs if name.split()[0] == group and i.get("warm_start")]
    return f"{min(n):,}-{max(n):,}" if min(n) != max(n) else f"{n[0]:,}"


def _teacher(runs: list) -> str:
    """The evaluation name of the controller the PPO runs start as: the one they correct
    (``residual_to``), else the one their warm start cloned (e.g. ``field+base``)."""
    info = next(i for name, i, _, _ in runs if name.startswith("ppo ") and i.get("warm_start"))
    base = info["train"].get("residual_to") or info["warm_start"]["teacher"]
    return base + ("+base" if info["train"]["residual"] else "")


def _against(ev: pd.DataFrame, c: str, refs: tuple[tuple[str, str], ...]) -> list[str]:
    """``c`` against each of ``refs`` ((controller, what it is)), paired on the same starts: mean success differences."""
    from swarm_env.evaluation import stats

    who = "PPO" if c == "ppo" else f"`{c}`"
    lines = []
    for ref, what in refs:
        part = ev[ev["controller"].isin([c, ref])]
        if ref not in set(part["controller"]) or c not in set(part["controller"]):
            continue
        summ = stats.summarize(part, metric="success", baseline=ref).set_index(["controller", "gamma"])
        cells = []
        for g in GAMMAS:
            r = summ.loc[(c, g)]
            cells.append(f"{g:g}: {r['diff']:+.2f} [{r['diff_low']:+.2f}, {r['diff_high']:+.2f}]")
        lines.append(f"* {who} minus {what}, paired mean success difference [95 % CI] at gamma " + ", ".join(cells) + ".")
    return lines


def _against_teacher(ev: pd.DataFrame, teacher: str) -> list[str]:
    """PPO against the controller it corrects and the PPO of the local observation; that one against its
    convoy and its ablations (paired, same starts)."""
    own = (
        (teacher, f"`{teacher}`, the controller it corrects"),
        ("ppo-local", "PPO correcting the convoy on the local observation (`ppo-local`)"),
    )
    local = (("convoy", "`convoy`, the controller it corrects"),
             ("ppo-pen0", "that training without an intervention penalty (`ppo-pen0`)"),
             ("ppo-beyond", "that training penalized only beyond the convoy's own filter changes (`ppo-beyond`)"),
             ("ppo-pen20", "that training with intervention penalty 20 (`ppo-pen20`)"),
             ("ppo-backoff", "that one correcting the convoy before it kept clear of its neighbours (`ppo-backoff`)"),
             ("ppo-pen5", "that one with intervention penalty 5 (`ppo-pen5`)"),
             ("ppo-rejoin", "that one correcting the convoy without its back-off (`ppo-rejoin`)"),
             ("ppo-lowgamma", "that one trained on gamma 0.5:2 only (`ppo-lowgamma`)"),
             ("ppo-gates", "`ppo-rejoin`'s training correcting the convoy without its rejoin gate (`ppo-gates`)"),
             ("ppo-scale1", "that one with the correction unbounded (`ppo-scale1`)"),
             ("ppo-convoy", "PPO of older defaults (penalty 0.5, no torn term: `ppo-convoy`)"),
             ("ppo-field", "PPO of the earlier defaults (`ppo-field`)"),
             ("ppo-cold", "PPO of the earlier defaults without the warm start (`ppo-cold`)"))  # fmt: skip
    return _against(ev, "ppo", own) + _against(ev, "ppo-local", local)


def _reading(ev: pd.DataFrame, summary: pd.DataFrame, teacher: str) -> list[str]:
    """What the tables say, in sentences whose every number comes from the rows."""
    mean = ev.groupby(["controller", "gamma"])["success"].mean()
    frag = ev.groupby(["controller", "gamma"])["fragmented"].mean()
    diff = summary.set_index(["controller", "gamma"])

    def at(c: str) -> str:
        return " / ".join(f"{mean.get((c, g), float('nan')):.2f}" for g in GAMMAS)

    def verdict(c: str, label: str) -> str:
        better = [f"{g:g}" for g in GAMMAS if diff.loc[(c, g), "diff_low"] > 0]
        worse = [f"{g:g}" for g in GAMMAS if diff.loc[(c, g), "diff_high"] < 0]
        if better:
            out = f"{label} beats the base model at gamma {', '.join(better)} (the paired difference's interval above 0)"
        else:
            out = f"{label} does not beat the base model at any gamma (every paired difference's interval reaches 0 or below)"
        return out + (f", and is below it at gamma {', '.join(worse)}" if worse else "")

    labels = {"ppo": "PPO", "ppo-best": "`ppo-best`", "ppo-row7": "`ppo-row7`", "ppo-std2": "`ppo-std2`",
              "ppo-std1": "`ppo-std1`",
              "ppo-modes": "`ppo-modes`", "ppo-push": "`ppo-push`",
              "ppo-local": "`ppo-local`",
              "ppo-pen20": "`ppo-pen20`",
              "ppo-pen0": "`ppo-pen0`",
              "ppo-beyond": "`ppo-beyond`",
              "ppo-backoff": "`ppo-backoff`",
              "ppo-pen5": "`ppo-pen5`", "ppo-rejoin": "`ppo-rejoin`",
              "ppo-lowgamma": "`ppo-lowgamma`",
              "ppo-gates": "`ppo-gates`", "ppo-scale1": "`ppo-scale1`",
              "ppo-convoy": "`ppo-convoy`",
              "ppo-field": "`ppo-field`",
              "ppo-cold": "`ppo-cold`", "mappo": "MAPPO", "ippo": "IPPO"}  # fmt: skip
    learned = [(c, label) for c, label in labels.items() if (c, GAMMAS[0]) in diff.index]
    ahead = [f"{g:g}" for g in GAMMAS if mean.get((teacher, g), 0.0) > mean.get(("ppo", g), 0.0) + 0.2]
    connected = ev[~ev["fragmented"].astype(bool)]
    low = connected[connected["gamma"] == GAMMAS[0]].groupby("controller")["success"].max()
    through = sorted(c for c, v in low.items() if v > 0)
    return [
        "* Mean success at gamma 0.5 / 1 / 5 / 20: "
        + ", ".join(f"{label} {at(c)}" for c, label in learned)
        + f", the base model {at('base')}, "
        + ", ".join(
            f"`{c}` {at(c)}" for c in ("dock", "convoy+base", "convoy", "field+base", "field") if (c, GAMMAS[0]) in mean.index
        )
        + ". "
        + "; ".join(verdict(c, label) for c, label in learned)
        + ".",
        (
            f"* `{teacher}`, the controller PPO starts as, is ahead of it by more than 0.2 at gamma {', '.join(ahead)}. "
            if ahead
            else f"* `{teacher}`, the controller PPO starts as, is nowhere ahead of it by more than 0.2. "
        )
        + f"At gamma {GAMMAS[0]:g}, the controllers that got a robot through in an episode that stayed connected: "
        f"{', '.join(through) or 'none'} (fragmented episodes there: {teacher} "
        f"{frag.get((teacher, GAMMAS[0]), float('nan')):.0%}, PPO {frag.get(('ppo', GAMMAS[0]), float('nan')):.0%}).",
        "* PPO's episodes fragmented: "
        + " / ".join(f"{frag.get(('ppo', g), float('nan')):.0%}" for g in GAMMAS)
        + " at gamma 0.5 / 1 / 5 / 20, the base model's "
        + " / ".join(f"{frag.get(('base', g), float('nan')):.0%}" for g in GAMMAS)
        + ": the filter keeps every pair apart (0 collisions), but nothing in it keeps the swarm connected.",
    ]


def _evaluation() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every controller's rows (the SB3 evaluation and the BenchMARL runs') and their summary."""
    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.evaluation import stats

    frames = [pd.read_csv(RL / "evaluation" / "evaluation.csv")]
    frames += [pd.read_csv(p) for p in sorted((RL / "benchmarl").glob("*.csv"))]
    ev = pd.concat(frames, ignore_index=True)
    return ev, stats.summarize(ev, metric="success", baseline="base")


def _times(scale) -> str:
    """ "0.1 times" or, per mode, "(0.1 docking, 0.3 as the convoy) times"."""
    from swarm_env.policies.residual import format_scale

    return f"({format_scale(scale)}) times" if isinstance(scale, dict) else f"{format_scale(scale)} times"


def render() -> str:
    from swarm_env.policies import ConvoyPolicy, DockPolicy

    cp = ConvoyPolicy().params()  # the convoy's distances as the evaluation ran it
    dp = DockPolicy()
    runs = run_folders()
    ev, summary = _evaluation()
    teacher = _teacher(runs)
    info = runs[0][1]
    t = info["train"]
    lines = [
        "# RL behind the safety filter: the gap task",
        "",
        "*Generated by `python docs/make_rl.py` from `docs/results/rl/`; the commands that made the results",
        "are in that script.*",
        "",
        "**Task** (`GapTask`, defaults): Case 1's 20 robots start 3 m before a wall whose opening is 2 m wide",
        "(the 5 x 4 swarm is 3 m wide; robots keep r_s / 2 = 0.4 m from the wall ends); a source 6 m behind",
        "the wall draws them. A robot has *passed* once it went through the opening and is 1 m behind the",
        "wall; success is the fraction passed, or 0 while the swarm's r_v graph is split. The reward's",
        "progress is the decrease of each robot's distance to that goal (a potential difference), plus",
        "10000 per robot while it counts towards success; see `GapTask` and `RewardWeights`.",
        "",
        f"**Training** (the defaults of `swarm-env train --task gap`, runs `ppo`): PPO, one policy shared by all "
        f"robots, trained as a correction to the hand-written `{t.get('residual_to')}` (`--residual-to`: the robots "
        f"receive its action plus {_times(t.get('correction_scale', 1.0))} the policy's (a correction of "
        "at most that many action units per axis: `--correction-scale`), "
        f"{'on top of the base model' if t['residual'] else 'without the base model'}; "
        "residual policy learning, `swarm_env.policies.residual`), so it starts exactly as that controller; "
        + (
            "each robot also observes its position relative to the opening's centre and its swarm's clock "
            "(`--observe-situation`: 53 entries), which the dock controller reads; "
            if info["task"].get("observe_situation")
            else ""
        )
        + f"{t['timesteps']:,} robot-steps per run ({t['num_swarms']} swarms x 20 robot slots), gamma drawn "
        f"log-uniformly from {t['gamma']} per swarm episode and observed by the policy, `{t['condition']}` condition, "
        f"intervention penalty {t['intervention_penalty']:g}"
        + (
            " on only the filter's change beyond what it makes of that controller's own action at the same state "
            "(`--penalty-beyond-teacher`: one more filter solve per step)"
            if t.get("penalty_beyond_teacher")
            else ""
        )
        + f", discount {t['discount']:g}, exploration noise of standard deviation e^{t['log_std_init']:g} times the "
        "correction's bound at the start (`--log-std-init`; PPO learns it), the task's reward weights but "
        + ", ".join(f"`{k}` {v:g}" for k, v in (t.get("reward") or {}).items())
        + (
            " (`RewardWeights`: the dock plan tears the swarm and joins it again late in the episode, so no term "
            "charges the tear, a robot alone on the way or the row's spacing; the success term counts whether it is "
            "joined again)"
            if t.get("residual_to") == "dock"
            else ""
        )
        + f", PPO stops an update's epochs once the approximate KL exceeds 1.5 x {t.get('target_kl')} "
        "(SB3's `target_kl` rule); progress and success are team rewards (each robot gets "
        f"the swarm's mean: `RewardWeights.team` {info['task']['reward_weights']['team']:g}). Before the first update the "
        "critic is fitted to the controller's discounted returns on one episode of every swarm (640,000 robot-steps, "
        "not counted in the budget; its time is in the wall time; `swarm_env.policies.cloning`), on the states whose "
        "return the episode settles: those of an episode that ends with every robot through, or at least 3 / (1 - "
        f"discount) steps before its time limit, {_value_samples(runs, 'ppo')} per run here (with discount "
        f"{t['discount']:g} only the first kind).",
        "",
        "`ppo-best` is each `ppo` run's `best/` checkpoint: the policy at the evaluation during training (4 episodes "
        "per gamma from other start states than these, at the start, every 3M robot-steps and at the end) with the highest mean "
        "success. `ppo-row7` is the same training correcting dock before its row followed gamma (7 slots a side "
        "wherever it docked, and it docked from gamma 0.85, so at gamma 0.5 it was the convoy; its runs keep that "
        "dock), as are all the dock trainings below. "
        "`ppo-std2` and `ppo-std1` are `ppo-row7`'s training exploring with a standard deviation of e^-2 and "
        "e^-1 of the correction's bound (`--log-std-init`), `ppo-modes` `ppo-std2`'s with the correction bounded "
        "per mode of dock, 0.1 action units where it docks and 0.3 where it is the convoy (`--correction-scale "
        "dock=0.1 convoy=0.3`: at gamma 0.5, 5 and 20 a bound, and so a noise, three times wider), `ppo-push` "
        "`ppo-std1`'s correcting dock before it gave way in the queue "
        "(`give_way=None`; its runs keep that dock). `ppo-local` are the defaults before those (`--residual-to "
        "convoy`, which brings back every default that follows the controller corrected): a correction of at most "
        "0.3 action units to the `convoy` on the local observation (no position, 50 entries), intervention penalty "
        "50 on every filter change, discount 0.99, the "
        "task's reward weights but `torn` 10000 (a swarm that tears loses 10000 per robot at once, given back if it "
        "reconnects). `ppo-pen20` is `ppo-local`'s training with an intervention penalty of 20 (the default before "
        "it), `ppo-pen0` without one, `ppo-beyond` with a penalty of 100 on only the filter's change beyond what it "
        "makes of the convoy's "
        "own action at the same state (`--penalty-beyond-teacher`: one more filter solve per step); `ppo-backoff` is "
        "`ppo-pen20`'s training correcting the convoy before it kept clear of its "
        "neighbours (trained at aa80686, "
        "the convoy as at eca78e7; the runs "
        "keep their convoy wherever they are used), `ppo-pen5` that one with a penalty of 5, `ppo-rejoin` that one "
        "correcting the convoy before its back-off (at 5186428), `ppo-lowgamma` that one with gamma drawn from 0.5:2 "
        "only (`--gamma 0.5:2`): it never saw gamma 5 or 20. `ppo-gates` is `ppo-rejoin`'s training correcting the "
        "convoy before its rejoin gate and back-off (at 3736a68). `ppo-scale1` is that one with the correction unbounded "
        "(`--correction-scale 1`). "
        "`ppo-convoy` are older defaults (at b921860): the correction unbounded, an intervention penalty of 0.5 and "
        "no torn term. "
        "`ppo-field` and `ppo-cold` are the earlier defaults (at a0d4ae2): the policy's action added to the base model, "
        "progress and success half each robot's own and half the swarm's mean (team 0.5), and for `ppo-field` a warm "
        "start that fits the policy's mean action to the `field` baseline's on the states `field+base` visits (and the "
        "critic to its returns); `ppo-cold` starts from a zero action. Why a warm start at all: the success of base "
        "model plus a push along the field is not monotone in the push (the table below), and a policy that starts at "
        "the base model meets the valley first. Two runs trained side by side on the 2-core machine (one core each), "
        "so the wall times are those of a loaded machine (`ppo-modes`' seeds 1 and 2 beside "
        "evaluations of 2 and 5 minutes too, `ppo-std2`'s and `ppo-std1`'s beside short evaluations and "
        "experiments with dock too, seeds 0-3 of `ppo-push` beside short evaluations), except: seed 4 of `ppo` and of "
        "`ppo-push` trained alone; seeds 0 and 1 of `ppo-pen0` trained beside a test run on "
        "both cores and its seed 4 alone, as did seed 4 of `ppo-beyond`; `ppo-backoff` seed 0 trained beside the test suite and "
        "short evaluations instead of a second training; seed 2 of `ppo-pen5` and of `ppo-rejoin` trained alone, "
        "and their seeds 0 and 3 beside short evaluations and tests; seed 4 of `ppo-gates` and of `ppo-scale1` trained "
        "alone, `ppo-scale1`'s beside a one-minute evaluation at its start. Five machines: `ppo-local`, `ppo-pen20` and "
        "`ppo-pen0` on an "
        "AMD EPYC virtual machine (`ppo-beyond` and, later, `ppo-push`, `ppo-std1`, `ppo-std2`, `ppo-row7`, `ppo-modes` "
        "and `ppo` on ones of that kind), "
        "`ppo-backoff` and `ppo-pen5` "
        "on another, "
        "`ppo-rejoin` and `ppo-lowgamma` on a third, "
        "`ppo-gates`, `ppo-scale1` and `ppo-convoy` on a fourth of that kind, the earlier defaults' on an Intel Xeon one "
        "with AVX-512; the machines are shared virtual ones "
        "(a run alone was not "
        "always faster than two side by side), so wall times compare within a group only.",
        "",
        "Base model + alpha x one action unit along the field (`python docs/make_rl.py --measure-push`, the "
        "evaluation's 20 start states; alpha 1 is `field+base`):",
        "",
        *push_table(),
        "",
        *training_table(runs),
        "",
        "**Evaluation**: deterministic actions, 20 episodes per (controller, gamma) from start states shared by every",
        "controller and run (seed 100), episodes of 1000 control periods. `field` is one action unit along the",
        "observed field direction; `field+base` adds it to the base model. `convoy` (`ConvoyPolicy`) is that push",
        "gated by each robot's own observation: it slides along a wall the field points into, slows for the",
        f"nearest neighbour ahead (none closer than {cp['ahead_stop']:g} m, full push from {cp['ahead_free']:g} m) and "
        f"waits for the nearest one behind (full push up to {cp['wait_full']:g} m, none from {cp['wait_stop']:g} m: r_v "
        f"is 1.5 m), and turns back towards the centroid of the neighbours it sees once even the nearest of them is "
        f"farther than {cp['rejoin_start']:g} m (wholly from {cp['rejoin_full']:g} m); pressed closer than "
        f"{cp['ahead_stop']:g} m to the robot ahead, it backs away from it ({cp['backoff']:g} action units at "
        f"{cp['backoff_full']:g} m), so that a robot wedged between a wall end and the one behind it gets room; last, "
        f"it takes away the part of its push towards any neighbour closer than {cp['clear_free']:g} m (two sweeps over "
        f"the neighbours; a lone one gets all of it from {cp['clear_stop']:g} m, and a robot straight ahead thus slows "
        f"the push from {cp['clear_free']:g} m, not {cp['ahead_free']:g}), so that it does not press on a robot beside "
        "it either and slides round one ahead.",
        "`convoy+base` adds it to the base model. `dock` (`DockPolicy`, which also reads each robot's position) docks "
        f"where the observed gamma is in {dp.gammas[0]:g}-{dp.gammas[1]:g}: the robots push through the opening in two "
        f"lanes, in turn (a robot waits while one nearer its lane, by more than {dp.give_way:g} m, is alongside it: "
        "without that, three robots press abreast into the opening, where the filter holds all three), and each one "
        f"that passed climbs a corridor along the back of the wall and docks sideways into a row of {dp.slots} slots a "
        f"side, or floor({dp.slot_rate:g} gamma) where that is fewer ({dock_slots(0.5)} at gamma 0.5: below gamma 1 "
        "the queue passes "
        "more slowly, and a row that has not filled when the episode ends leaves the swarm torn), which a bridge joins "
        "to the queue; elsewhere it is the convoy, so its rows at gamma 5 and 20 are the convoy's, and a run "
        "correcting it corrects the convoy there. `mappo` and `ippo` are BenchMARL's",
        "(the `torchrl` extra, `docs/marl.md`), trained with 5,000,000 robot-steps (250,000 swarm-steps of 20",
        "robots: a third of PPO's budget here), the same gamma range, residual actions and episode length, 4 passes",
        "over each batch of 1000 swarm-steps, 3 seeds each, evaluated on 10 episodes (the first 10 start states); no",
        "intervention penalty (the TorchRL env has none by default), no warm start, full team rewards (the reward",
        "defaults when they ran).",
        "The hand-written controllers' rows are the same bit for bit on every run of this evaluation; a trained",
        "policy's single episodes can end differently on another CPU (torch's kernels round the MLP differently",
        "and the closed loop amplifies it), its means within their intervals.",
        "Intervals: interquartile mean over runs x episodes with a stratified-bootstrap 95 % interval",
        "(`swarm_env.evaluation.stats`: episodes and runs resampled); diff: the paired difference to the base",
        "model on the same start states.",
        "",
        *_results_table(summary, ev),
        "",
        "## Reading",
        "",
        *_reading(ev, summary, teacher),
        *_against_teacher(ev, teacher),
        "",
        "## How fast the swarm passes",
        "",
        *horizon_lines(),
        *crossing_lines(),
        "",
        "## What the filter lets a swarm do below gamma 2",
        "",
        *ceiling_lines(),
        "## Against the targets of the protocol",
        "",
        *done_when(ev, summary),
        *done_when(ev, summary, "ppo-best"),
        *done_when(ev, summary, "ppo-row7"),
        *done_when(ev, summary, "ppo-std2"),
        *done_when(ev, summary, "ppo-std1"),
        *done_when(ev, summary, "ppo-modes"),
        *done_when(ev, summary, "ppo-push"),
        *done_when(ev, summary, "ppo-local"),
        *done_when(ev, summary, "ppo-pen20"),
        *done_when(ev, summary, "ppo-pen0"),
        *done_when(ev, summary, "ppo-beyond"),
        *done_when(ev, summary, "ppo-backoff"),
        *hand_written_targets(ev, ("convoy", "convoy+base", "dock")),
        *target_lines(),
        "",
        "## On start states no rule was tuned on",
        "",
        *heldout_lines(),
        "",
        "Figures (PPO and the hand-written controllers): `docs/results/rl/evaluation/success_vs_gamma.png` (IQM and "
        "interval against gamma) and `docs/results/rl/evaluation/learning_curves.png` (the deterministic "
        "evaluation during training, IQM over seeds with a band).",
        "",
    ]
    return "\n".join(lines)


#: The measurements docs/rl.md reads beside the runs (each writes its rows under docs/results/rl/).
MEASURE = {"--measure-push": measure_push, "--measure-ceiling": measure_ceiling, "--measure-horizon": measure_horizon,
           "--measure-heldout": measure_heldout, "--measure-dock": measure_dock}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    if argv and argv[0] in MEASURE:
        MEASURE[argv[0]]()
        return 0
    text = render()
    if argv and argv[0] == "--check":
        if (DOCS / "rl.md").read_text() != text:
            print("docs/rl.md is out of date: run python docs/make_rl.py", file=sys.stderr)
            return 1
        return 0
    (DOCS / "rl.md").write_text(text)
    print(f"wrote {DOCS / 'rl.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
