"""What the sampled filter lets a swarm do below gamma 2, measured without any learned or gated controller
(``python docs/make_rl.py --measure-ceiling`` runs it into docs/results/rl/ceiling/), and the sentences
docs/make_rl.py writes from its rows.

Three measurements:

* **following**: two robots in open space, a leader driven at a constant speed and a follower pushing
  one action unit after it; the distance at which the follower keeps up, under each condition;
* **formations**: 20 robots laid out ahead of time in files, lanes and zigzags just before the opening,
  every robot pushing one action unit straight through it (+x) for the protocol's 1000 control periods:
  what passes when no controller holds anything back;
* **the paper's condition**: ``convoy`` on the protocol's start states under ``condition="paper"``, the
  filter without the zero-order-hold guarantee;

and the privileged references of docs/rl_planner.py (``lanes``, ``planner``) on those start states.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
from rl_planner import PLAN, ROW, measure_planner, planner_lines, planner_table

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # the package of this checkout
OUT = DOCS / "results" / "rl" / "ceiling"
GAMMAS = (0.5, 1.0, 5.0, 20.0)

#: The following measurement: leader speeds (m/s), gammas, conditions, control periods, and the last
#: periods averaged over (a follower at the edge of the paper condition's rows chatters about it).
FOLLOW_SPEEDS, FOLLOW_GAMMAS, FOLLOW_CONDITIONS = (0.1, 0.2, 0.4, 0.8), (0.5, 1.0, 2.0), ("sampled", "paper")
FOLLOW_STEPS, FOLLOW_MEAN_OVER = 5000, 500


def _follow_rows() -> list[dict]:
    """:func:`swarm_env.evaluation.safety.following` at every (gamma, speed) of FOLLOW_GAMMAS x FOLLOW_SPEEDS
    and every condition of FOLLOW_CONDITIONS (Case 1; the leader from (-60, 0) m, far from the gap's wall)."""
    from swarm_env.evaluation.safety import following

    grid = pd.DataFrame([(g, v) for g in FOLLOW_GAMMAS for v in FOLLOW_SPEEDS], columns=["gamma", "leader_speed"])
    rows = []
    for condition in FOLLOW_CONDITIONS:
        out = following(1, grid["gamma"], grid["leader_speed"], condition, FOLLOW_STEPS, FOLLOW_MEAN_OVER)
        rows += pd.DataFrame({"condition": condition, **grid, "distance": out["distance"],
                              "distance_range": out["distance_range"], "follower_speed": out["follower_speed"],
                              "leader_speed_reached": out["leader_speed"]}).to_dict("records")  # fmt: skip
    return rows


def formations() -> dict[str, object]:
    """The laid-out starts (20 robots, front robot at x = -1 m): name -> positions (20, 2); each robot's
    start y is its lane (:func:`_formation_rows`)."""
    import numpy as np

    k, side = np.arange(20), np.where(np.arange(20) % 2, 0.45, -0.45)
    axis = np.zeros(20)
    return {
        "file on the axis, 1 m apart": np.stack([-1.0 - k, axis], -1),
        "file on the axis, 1.45 m apart": np.stack([-1.0 - 1.45 * k, axis], -1),
        "two lanes (y = +-0.45 m), rows 1 m apart": np.stack([-1.0 - (k // 2), side], -1),
        "two lanes, rows 1.45 m apart": np.stack([-1.0 - 1.45 * (k // 2), side], -1),
        "two lanes, rows 3.3 m apart (torn from the start)": np.stack([-1.0 - 3.3 * (k // 2), side], -1),
        "zigzag (y = +-0.45 m), 0.5 m steps": np.stack([-1.0 - 0.5 * k, side], -1),
        "zigzag, 0.725 m steps": np.stack([-1.0 - 0.725 * k, side], -1),
    }


#: A robot that ends within this far of the wall's line, beside the opening (|y| >= 1 m), not through: stuck there.
STUCK_WITHIN = 0.6


def _formation_rows() -> list[dict]:
    """Every formation at every gamma of GAMMAS, each robot pushing one action unit along +x and back to
    its start lane, a = (1, 2 (y_lane - y)) / ||.|| (no gates, no field; positions read from the state):
    the fractions passed and through, success, fragmented, and the robots left stuck beside the opening,
    at the episode's end (1000 periods or all passed)."""
    import numpy as np

    from swarm_env.config import SwarmConfig
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.rollout import rollout
    from swarm_env.tasks import make_task

    config = SwarmConfig.resolve(1)
    shapes = formations()
    names = [n for n in shapes for _ in GAMMAS]
    gammas = np.tile(np.array(GAMMAS), len(shapes))
    pipe = SwarmPipeline(config, make_task("gap", config), batch_size=len(names), gamma=gammas, condition="sampled",
                         max_episode_steps=1000)  # fmt: skip
    starts = np.repeat(np.stack(list(shapes.values())), len(GAMMAS), axis=0)
    pipe.reset(positions=starts)
    last: dict[str, np.ndarray] = {}

    def record(r) -> None:
        # the state the step left is pipe.core's; an ended episode's keeps its last step below
        x = np.where(r.active[:, None, None], pipe.core.positions, r.transition.prev_positions)
        stuck = ((x[..., 0] > -STUCK_WITHIN) & (x[..., 0] < 0.0) & (np.abs(x[..., 1]) >= 1.0)).sum(axis=1)
        values = {k: np.asarray(r.infos.swarm[k], dtype=np.float64) for k in ("passed", "through", "success", "fragmented")}
        for key, value in {**values, "stuck": stuck.astype(np.float64)}.items():
            last[key] = np.where(r.active, value, last.get(key, value))  # an ended episode keeps its last step

    def push(_):
        y = pipe.core.positions[..., 1]
        a = np.stack([np.ones_like(y), 2.0 * (starts[..., 1] - y)], -1)
        return a / np.linalg.norm(a, axis=-1, keepdims=True)

    rollout(pipe, push, 1000, rewards=True, on_step=record, until_done=True)
    return pd.DataFrame({"formation": names, "gamma": gammas, **{k: v for k, v in last.items()}}).to_dict("records")


def measure_ceiling() -> None:
    """Run the measurements into OUT (following.csv, formations.csv, paper_condition.csv, planner.csv)."""
    from swarm_env.evaluation.episodes import evaluate

    OUT.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(_follow_rows()).to_csv(OUT / "following.csv", index=False)
    pd.DataFrame(_formation_rows()).to_csv(OUT / "formations.csv", index=False)
    df = evaluate({"convoy": "convoy"}, task="gap", gammas=GAMMAS, condition="paper", episodes=20, seed=100)
    df.to_csv(OUT / "paper_condition.csv", index=False)
    measure_planner()
    print(f"wrote {OUT}/following.csv, formations.csv, paper_condition.csv")


def _fmt(values) -> str:
    return " / ".join(f"{v:.2f}" for v in values)


def stream_estimate(gamma: float, cfg, gap: float, seconds: float) -> tuple[int, float]:
    """Steady, connected flow through an opening of ``gap`` metres: how many streams fit abreast (robot
    centres within gap / 2 - r_s / 2 of the axis, neighbours at least r_s apart), and the fraction of the
    swarm they pass in ``seconds`` if each robot keeps its predecessor in sight (d <= r_v) and so moves at
    v = gamma (d - r_s) / 2: v / d = gamma (1 - r_s / r_v) / 2 robots per second per stream at best."""
    import math

    streams = 1 + math.floor((gap - cfg.r_s) / cfg.r_s + 1e-9)
    rate = gamma * (1.0 - cfg.r_s / cfg.r_v) / 2.0
    return streams, min(1.0, streams * rate * seconds / cfg.n_robots)


def _following() -> tuple[pd.DataFrame, dict[str, float], dict[str, pd.DataFrame]]:
    """following.csv with each condition's law beside it, its coefficients and the settled rows it is checked on."""
    from swarm_env.config import SwarmConfig

    cfg = SwarmConfig.resolve(1)
    fol = pd.read_csv(OUT / "following.csv")
    # the settled distance each condition's row gives: sampled h = 2 v / gamma (each robot's coasting point may
    # advance by half the pair's allowed decay gamma T_c h per period); paper (12) with s = 0: h = 2 T_c eta v / (m gamma)
    coef = {"sampled": 2.0, "paper": 2.0 * cfg.T_c * cfg.eta / cfg.m}
    fol["law"] = cfg.r_s + fol["condition"].map(coef) * fol["leader_speed"] / fol["gamma"]
    kept = fol["follower_speed"].sub(fol["leader_speed"]).abs() < 0.01 * fol["leader_speed"]
    seen = fol["law"] < cfg.r_v  # the paper's rows stop at r_v
    dev = {c: fol[kept & (fol["condition"] == c) & ((c == "sampled") | seen)] for c in coef}
    return fol.assign(seen=seen), coef, dev


def ceiling_lines() -> list[str]:
    """The section of docs/rl.md on what the sampled filter allows, every number from the rows of measure_ceiling."""
    from swarm_env.config import SwarmConfig
    from swarm_env.tasks.gap import GapTask

    cfg = SwarmConfig.resolve(1)
    gap, seconds = GapTask().gap, 1000 * cfg.T_c
    fol, coef, dev = _following()
    err = {c: (d["distance"] - d["law"]).abs().max() for c, d in dev.items()}
    cap = {g: g * (cfg.r_v - cfg.r_s) / 2.0 for g in (0.5, 1.0)}
    edge = fol[(fol["condition"] == "paper") & ~fol["seen"]]
    est = {g: stream_estimate(g, cfg, gap, seconds) for g in (0.5, 1.0)}
    ev = pd.read_csv(DOCS / "results" / "rl" / "evaluation" / "evaluation.csv")
    mean = ev.groupby(["controller", "gamma"])["success"].mean()
    shown = [c for c in ("convoy", "ppo-local", "ppo-pen0") if (c, 0.5) in mean]
    ratio = ", ".join(f"`{c}` x{mean[(c, 1.0)] / mean[(c, 0.5)]:.1f}" for c in shown)
    lines = [
        f"Below gamma 2 success on the local observation grows about as fast as gamma: from gamma 0.5 to 1, {ratio}. What "
        "the sampled filter",
        "lets robots do there, measured without any gated or learned controller (`python docs/make_rl.py",
        "--measure-ceiling`, rows in `docs/results/rl/ceiling/`):",
        "",
        "* **A follower keeps a constant distance only from r_s + 2 v / gamma.** Two robots in open space, a leader "
        f"driven at {' / '.join(f'{v:g}' for v in FOLLOW_SPEEDS)} m/s and a follower pushing one action unit after it, "
        f"gamma {' / '.join(f'{g:g}' for g in FOLLOW_GAMMAS)}, {FOLLOW_STEPS} control periods, the last "
        f"{FOLLOW_MEAN_OVER} averaged (`following.csv`): under the sampled condition the follower settles at the "
        f"leader's speed at d = r_s + 2 v / gamma ({len(dev['sampled'])} of {int((fol['condition'] == 'sampled').sum())} "
        f"pairs settled, within {err['sampled']:.1e} m of it). A robot's share of a pair's row bounds how far its own "
        "coasting point may advance towards the other's: by half the pair's allowed decay, gamma T_c h / 2 per period "
        "when both move alike (h = d - r_s); what the other robot does next earns it nothing. So a follower holds a "
        f"constant distance within sight of its leader (d < r_v = {cfg.r_v:g} m) only at up to gamma (r_v - r_s) / 2 = "
        f"{cap[0.5]:.3f} / {cap[1.0]:.2f} m/s at gamma 0.5 / 1 (it moves faster while the gap opens). The paper's "
        f"condition (12) keeps up from d = r_s + 2 T_c eta v / (m gamma) = r_s + {coef['paper']:g} v / gamma "
        f"({len(dev['paper'])} pairs within {err['paper']:.1e} m): a margin {coef['sampled'] / coef['paper']:.1f} times "
        "smaller"
        + (
            f"; its rows stop at r_v, and behind a leader at {edge['leader_speed'].iloc[0]:g} m/s at gamma "
            f"{edge['gamma'].iloc[0]:g} (the law: {edge['law'].iloc[0]:.2f} m) the follower rides the edge of sight, "
            f"at a mean {edge['distance'].iloc[0]:.2f} m (range {edge['distance_range'].iloc[0]:.3f} m)."
            if len(edge)
            else "."
        ),
        f"* **Steady, connected flow.** The {gap:g} m opening fits {est[1.0][0]} streams of robots abreast (centres "
        f"within {gap / 2 - cfg.r_s / 2:g} m of the axis, at least r_s apart). A stream whose robots keep their "
        "predecessor in sight passes at most v / d = gamma (1 - r_s / r_v) / 2 robots per second, so in steady "
        f"flow the streams pass at most {est[0.5][1]:.2f} / {est[1.0][1]:.2f} of the 20 robots in the protocol's "
        f"{seconds:g} s at gamma 0.5 / 1 (`stream_estimate` in docs/rl_ceiling.py). It is an estimate, not a bound: "
        "a flow whose gaps open as "
        "it goes, or one that tears and joins again before the episode ends, can pass more.",
    ]
    form = pd.read_csv(OUT / "formations.csv")
    lines += [
        "* **Laid out ahead of time, pushing flat out.** 20 robots placed just before the opening (front robot at "
        "x = -1 m), each pushing one action unit along +x and back to its start lane (a = (1, 2 (y_lane - y)), "
        "normalized; no gates, no field) for the protocol's 1000 periods: the fraction passed (fragmented or not), "
        "and success (0 when the swarm ends torn):",
        "",
        "| formation | passed at gamma 0.5 / 1 / 5 / 20 | success at gamma 0.5 / 1 / 5 / 20 |",
        "|---|---|---|",
    ]
    g = form.set_index(["formation", "gamma"])
    for name in formations():
        row = g.loc[name]
        lines.append(f"| {name} | {_fmt(row['passed'].loc[list(GAMMAS)])} | {_fmt(row['success'].loc[list(GAMMAS)])} |")
    low = form[form["gamma"] <= 1.0]
    best = low.groupby("gamma")["passed"].max()
    lane_offset = max(abs(float(y)) for shape in formations().values() for y in shape[:, 1])
    connected = int((low["fragmented"] < 0.5).sum())
    stuck = int(form["stuck"].sum())
    lines += [
        "",
        f"  At gamma 0.5 / 1 the most any of them passes is {_fmt(best.loc[[0.5, 1.0]])}, "
        + (
            "and none ends connected: the robots ahead outrun the ones behind."
            if connected == 0
            else f"and {connected} of {len(low)} end connected."
        )
        + (
            " No robot is left stuck beside the opening."
            if stuck == 0
            else f" {stuck} robot-ends are left stuck beside the opening (within {STUCK_WITHIN:g} m of the wall)."
        )
        + " Laid out, they skip the reforming that the protocol's 5 x 4 start needs; their lanes run at most "
        f"{lane_offset:g} m off the axis, and from the protocol's own starts lanes farther out pass more "
        "(`lanes` below).",
    ]
    pap = pd.read_csv(OUT / "paper_condition.csv")
    conv = ev[ev["controller"] == "convoy"].groupby("gamma")
    p = pap.groupby("gamma")
    lines += [
        f"* **The paper's condition** (`paper_condition.csv`): `convoy` on the same 20 start states passes "
        f"{_fmt(p['success'].mean().loc[list(GAMMAS)])} at gamma {' / '.join(f'{x:g}' for x in GAMMAS)} (under the "
        f"sampled condition {_fmt(conv['success'].mean().loc[list(GAMMAS)])}), with "
        + " / ".join(str(int(v)) for v in p["collisions"].sum().loc[list(GAMMAS)])
        + " robot-pair-steps closer than r_s (sampled: "
        + " / ".join(str(int(v)) for v in conv["collisions"].sum().loc[list(GAMMAS)])
        + f"): x{p['success'].mean()[0.5] / conv['success'].mean()[0.5]:.1f} / "
        f"x{p['success'].mean()[1.0] / conv['success'].mean()[1.0]:.1f} as much at gamma 0.5 / 1 without the "
        "sampled condition's guarantee, colliding from gamma 5.",
        *planner_lines(),
    ]
    return lines


def dock_slots(gamma: float) -> int:
    """How many slots a side `dock`'s row has at ``gamma`` (DockPolicy.row_slots on a robot observing it)."""
    import numpy as np

    from swarm_env.policies import DockPolicy

    obs = np.zeros((1, 53), np.float32)
    obs[0, 47], obs[0, 48] = np.log10(np.float32(gamma)), 1.0  # the control entries after K = 8 neighbours
    return int(DockPolicy().row_slots(obs)[0])


#: The evaluated controllers that read each robot's position (the situation entries): dock and the runs correcting it.
READ_POSITION = ("dock", "ppo", "ppo-best", "ppo-row7", "ppo-std2", "ppo-std1", "ppo-modes", "ppo-push")


def target_lines() -> list[str]:
    """The targets section's sentence on the two targets below gamma 2, from the ceiling's rows and the evaluation's."""
    from swarm_env.config import SwarmConfig
    from swarm_env.evaluation.stats import iqm
    from swarm_env.tasks.gap import GapTask

    cfg = SwarmConfig.resolve(1)
    est = {g: stream_estimate(g, cfg, GapTask().gap, 1000 * cfg.T_c)[1] for g in (0.5, 1.0)}
    form = pd.read_csv(OUT / "formations.csv")
    best = form[form["gamma"] <= 1.0].groupby("gamma")["passed"].max()
    pmean, _, psucc_iqm, episodes = planner_table()
    plan = pmean.loc[("planner", PLAN["lane"])]
    row = pmean.loc[("row", ROW["lane"])]
    row_iqm = psucc_iqm.loc[("row", ROW["lane"])]
    ev = pd.read_csv(DOCS / "results" / "rl" / "evaluation" / "evaluation.csv")
    mean = ev.groupby(["controller", "gamma"])["success"].mean().round(2)
    margin = plan.loc[0.5, "success"] - ev[(ev["controller"] == "base") & (ev["gamma"] == 0.5)]["success"].mean()
    torn = round(plan.loc[0.5, "fragmented"] * episodes)

    # acting on the local observation (the dock controller and the PPO runs that correct it read the position too)
    plain = mean.drop(index=list(READ_POSITION), level="controller", errors="ignore")

    def top(g: float) -> str:
        at = plain.xs(g, level="gamma")
        names = ", ".join(f"`{c}`" for c in at.index[at == at.max()])
        return f"{at.max():.2f} at gamma {g:g} ({names})"

    lines = []
    if "dock" in set(ev["controller"]):
        at1 = ev[(ev["controller"] == "dock") & (ev["gamma"] == 1.0)]["success"]
        ppo1 = ev[(ev["controller"] == "ppo") & (ev["gamma"] == 1.0)]["success"]
        lines.append(
            "* At gamma 1 the hand-written `dock` (`swarm_env.policies.DockPolicy`: the privileged `row` plan above as a rule "
            "each robot follows alone, its queue giving way, which the plan's does not, from its own observation and its "
            "position from the situation entries, "
            f"which the local observation lacks) meets the IQM target: {iqm(at1.to_numpy()):.2f} (mean "
            f"{at1.mean():.2f}); the default training, which corrects it (`ppo`, its runs' episodes pooled), has "
            f"{iqm(ppo1.to_numpy()):.2f} (mean {ppo1.mean():.2f}). On the local observation no controller comes near "
            f"them: the best mean success is {top(1.0)}."
        )
    base_low = ev[(ev["controller"] == "base") & (ev["gamma"] == 0.5)]["success"].mean()
    low = mean.xs(0.5, level="gamma")
    meets = [c for c in low.index if c != "base" and low[c] >= round(base_low + 0.3, 2)]
    row_torn = row.loc[0.5, "fragmented"]
    heldout = pd.read_csv(DOCS / "results" / "rl" / "heldout" / "evaluation.csv")
    held_dock = heldout[heldout["controller"] == "dock"].groupby("gamma")
    held, held_torn = held_dock["success"].mean(), held_dock["fragmented"].mean()
    lines.append(
        (
            f"* At gamma 0.5 base + 0.3 is met by {', '.join(f'`{c}` ({low[c]:.2f})' for c in meets)}"
            + (", all reading each robot's position" if set(meets) <= set(READ_POSITION) else "")
            + f": `dock`'s row there has {dock_slots(0.5)} slots a side, which fill within the episode, where the "
            f"`row` plan's {ROW['slots']} leave {row_torn:.0%} of its episodes torn (success "
            f"{row.loc[0.5, 'success']:.2f}); its slots per gamma were chosen on these start states, and on the "
            f"held-out ones below it passes {held.loc[0.5]:.2f} at gamma 0.5 ({held_torn.loc[0.5]:.0%} torn). "
            if meets
            else "* At gamma 0.5 no controller meets base + 0.3. "
        )
        + "Among the evaluated ones on the local observation the best mean success is "
        f"{top(0.5)}; the privileged `planner` (it sees every robot, tears the swarm and joins it again) reaches "
        f"{plan.loc[0.5, 'success']:.2f}, {margin:+.2f} over the base model ({torn} of its {episodes} episodes "
        f"torn). Steady, connected flow through the opening would pass at most {est[0.5]:.2f} / {est[1.0]:.2f} "
        "at gamma 0.5 / 1 under the filter's following law, and columns laid out before the opening and pushing "
        f"flat out pass {best.loc[0.5]:.2f} / {best.loc[1.0]:.2f}, all torn; the privileged `row` plan reaches an "
        f"IQM success of {row_iqm.loc[1.0]:.2f} at gamma 1 (mean {row.loc[1.0, 'success']:.2f}). These plans were "
        "tuned by hand on the evaluation's own start states. What a policy would have to learn is what they do: "
        'tear the swarm, and join it again before the last step without closing on anyone head-on. See "What '
        'the filter lets a swarm do below gamma 2" above.'
    )
    return lines
