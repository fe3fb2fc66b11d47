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
  filter without the zero-order-hold guarantee.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pandas as pd

DOCS = Path(__file__).resolve().parent
OUT = DOCS / "results" / "rl" / "ceiling"
GAMMAS = (0.5, 1.0, 5.0, 20.0)

#: The following measurement: leader speeds (m/s), gammas, conditions and control periods.
FOLLOW_SPEEDS, FOLLOW_GAMMAS, FOLLOW_CONDITIONS, FOLLOW_STEPS = (0.1, 0.2, 0.4, 0.8), (0.5, 1.0, 2.0), ("sampled", "paper"), 3000


def _follow_rows() -> list[dict]:
    """The leader at each speed of FOLLOW_SPEEDS along +x from (-60, 0) m (far from the gap's wall), the
    follower 1 m behind it pushing one action unit along +x; the distance and speeds after FOLLOW_STEPS."""
    import numpy as np

    from swarm_env.config import SwarmConfig
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import make_task

    start = ((-60.0, 0.0), (-61.0, 0.0))
    config = dataclasses.replace(SwarmConfig.resolve(1), n_robots=2, initial_positions=start)
    grid = [(g, v) for g in FOLLOW_GAMMAS for v in FOLLOW_SPEEDS]
    gammas, speeds = np.array([g for g, _ in grid]), np.array([v for _, v in grid])
    rows = []
    for condition in FOLLOW_CONDITIONS:
        pipe = SwarmPipeline(config, make_task("gap", config), batch_size=len(grid), gamma=gammas, condition=condition,
                             max_episode_steps=FOLLOW_STEPS + 1)  # fmt: skip
        pipe.reset(positions=np.broadcast_to(np.array(start), (len(grid), 2, 2)))
        actions = np.zeros((len(grid), 2, 2))
        actions[:, 0, 0] = speeds * config.eta / pipe.action_scale  # a free robot settles at u / eta
        actions[:, 1, 0] = 1.0
        for _ in range(FOLLOW_STEPS):
            pipe.advance(actions)
        x, v = pipe.core.positions, pipe.core.velocities
        rows += pd.DataFrame({"condition": condition, "gamma": gammas, "leader_speed": speeds,
                              "distance": x[:, 0, 0] - x[:, 1, 0], "follower_speed": v[:, 1, 0],
                              "leader_speed_reached": v[:, 0, 0]}).to_dict("records")  # fmt: skip
    return rows


def formations() -> dict[str, object]:
    """The laid-out starts (20 robots, front robot at x = -1 m): name -> positions (20, 2). The files
    alternate y = +-0.02 m so that no robot starts exactly between the two wall ends."""
    import numpy as np

    k, side = np.arange(20), np.where(np.arange(20) % 2, 0.45, -0.45)
    wobble = 0.02 * (-1.0) ** k
    return {
        "file, 1 m apart": np.stack([-1.0 - k, wobble], -1),
        "file, 1.45 m apart": np.stack([-1.0 - 1.45 * k, wobble], -1),
        "two lanes (y = +-0.45 m), rows 1 m apart": np.stack([-1.0 - (k // 2), side], -1),
        "two lanes, rows 1.45 m apart": np.stack([-1.0 - 1.45 * (k // 2), side], -1),
        "two lanes, rows 3.3 m apart (torn from the start)": np.stack([-1.0 - 3.3 * (k // 2), side], -1),
        "zigzag (y = +-0.45 m), 0.5 m steps": np.stack([-1.0 - 0.5 * k, side], -1),
        "zigzag, 0.725 m steps": np.stack([-1.0 - 0.725 * k, side], -1),
    }


def _formation_rows() -> list[dict]:
    """Every formation at every gamma of GAMMAS, all robots pushing one unit along +x (no gates, no field):
    the fractions passed and through, success and fragmented at the episode's end (1000 periods or all passed)."""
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
    pipe.reset(positions=np.repeat(np.stack(list(shapes.values())), len(GAMMAS), axis=0))
    last: dict[str, np.ndarray] = {}

    def record(r) -> None:
        for key in ("passed", "through", "success", "fragmented"):
            value = np.asarray(r.infos.swarm[key], dtype=np.float64)
            last[key] = np.where(r.active, value, last.get(key, value))  # an ended episode keeps its last step

    push = np.zeros((len(names), 20, 2))
    push[..., 0] = 1.0
    rollout(pipe, lambda _: push, 1000, rewards=True, on_step=record, until_done=True)
    return pd.DataFrame({"formation": names, "gamma": gammas, **{k: v for k, v in last.items()}}).to_dict("records")


def measure_ceiling() -> None:
    """Run the three measurements into OUT (following.csv, formations.csv, paper_condition.csv)."""
    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.evaluation.episodes import evaluate

    OUT.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(_follow_rows()).to_csv(OUT / "following.csv", index=False)
    pd.DataFrame(_formation_rows()).to_csv(OUT / "formations.csv", index=False)
    df = evaluate({"convoy": "convoy"}, task="gap", gammas=GAMMAS, condition="paper", episodes=20, seed=100)
    df.to_csv(OUT / "paper_condition.csv", index=False)
    print(f"wrote {OUT}/following.csv, formations.csv, paper_condition.csv")


def lane_estimate(gamma: float, v_max: float, r_s: float, seconds: float, lead: float = 2.0, n: int = 10) -> int:
    """Robots one lane passes in ``seconds`` at a constant spacing d, every robot at the speed the
    following law allows, v = min(v_max, gamma (d - r_s) / 2), its k-th robot passing (lead + (k - 1) d) / v
    after the start (the front robot ``lead`` metres from having passed); the best d, at most ``n``."""
    import numpy as np

    d = np.linspace(r_s + 1e-3, 60.0, 60000)
    v = np.minimum(v_max, gamma * (d - r_s) / 2.0)
    k = np.floor(1.0 + (seconds * v - lead) / d)
    return int(np.clip(k, 0, n).max())


def _fmt(values) -> str:
    return " / ".join(f"{v:.2f}" for v in values)


def ceiling_lines() -> list[str]:
    """The section of docs/rl.md on what the sampled filter allows, every number from the rows of measure_ceiling."""

    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.config import SwarmConfig
    from swarm_env.control import ControlSpec
    from swarm_env.training import TrainConfig

    cfg = SwarmConfig.resolve(1)
    fol = pd.read_csv(OUT / "following.csv")
    # the settled distance each condition's row predicts: sampled h = 2 v / gamma (each robot's half of the pair's
    # per-period decay gamma T_c h, whatever the other does); paper (12) with s = 0: h = 2 T_c eta v / (m gamma)
    coef = {"sampled": 2.0, "paper": 2.0 * cfg.T_c * cfg.eta / cfg.m}
    fol["law"] = cfg.r_s + fol["condition"].map(coef) * fol["leader_speed"] / fol["gamma"]
    kept = fol["follower_speed"].sub(fol["leader_speed"]).abs() < 0.01 * fol["leader_speed"]
    seen = fol["law"] < cfg.r_v  # the paper's rows stop at r_v: a follower beyond it is not held at all
    dev = {c: fol[kept & (fol["condition"] == c) & ((c == "sampled") | seen)] for c in coef}
    err = {c: (d["distance"] - d["law"]).abs().max() for c, d in dev.items()}
    cap = {g: g * (cfg.r_v - cfg.r_s) / 2.0 for g in (0.5, 1.0)}
    per_s = {g: g / 2.0 for g in (0.5, 1.0)}
    periods = 1000
    lost = fol[(fol["condition"] == "paper") & ~seen]
    unit = ControlSpec().action_scale / cfg.eta  # the speed one action unit settles at
    scale = TrainConfig().correction_scale  # the default PPO: the convoy's unit push plus this per axis
    pushes = {
        "one action unit": unit,
        f"the default PPO's largest push (1 + {scale:g} sqrt 2 units)": (1 + scale * 2**0.5) * unit,
    }
    est = {(name, g): 2 * lane_estimate(g, v, cfg.r_s, periods * cfg.T_c) for name, v in pushes.items() for g in (0.5, 1.0)}
    ev = pd.read_csv(DOCS / "results" / "rl" / "evaluation" / "evaluation.csv")
    mean = ev.groupby(["controller", "gamma"])["success"].mean()
    ratio = ", ".join(f"`{c}` x{mean[(c, 1.0)] / mean[(c, 0.5)]:.1f}" for c in ("convoy", "ppo", "ppo-pen0") if (c, 0.5) in mean)
    lines = [
        f"Below gamma 2 success grows about as fast as gamma: from gamma 0.5 to 1, {ratio}. Why, measured without",
        "any gated or learned controller (`python docs/make_rl.py --measure-ceiling`, rows in",
        "`docs/results/rl/ceiling/`):",
        "",
        f"* **A follower keeps up only from r_s + 2 v / gamma.** Two robots in open space, a leader driven at "
        f"{' / '.join(f'{v:g}' for v in FOLLOW_SPEEDS)} m/s and a follower pushing one action unit after it, "
        f"gamma {' / '.join(f'{g:g}' for g in FOLLOW_GAMMAS)}, {FOLLOW_STEPS} control periods (`following.csv`): under "
        f"the sampled condition the follower settles at the leader's speed at d = r_s + 2 v / gamma "
        f"({len(dev['sampled'])} of {int((fol['condition'] == 'sampled').sum())} pairs settled, within "
        f"{err['sampled']:.1e} m of it). Each robot's share of a pair's row lets its coasting point close on the other's "
        "by at most half the margin's allowed decay, gamma T_c h / 2 per period, whatever the other robot does, so "
        "following at v takes a margin h = d - r_s of 2 v / gamma. A follower within sight (d < r_v = "
        f"{cfg.r_v:g} m) thus moves at most gamma (r_v - r_s) / 2 = {cap[0.5]:.3f} / {cap[1.0]:.2f} m/s at gamma "
        f"0.5 / 1, and a single file of robots d apart passes v / d = gamma (1 - r_s / d) / 2 robots per second: "
        f"fewer than gamma / 2 however far apart they run, so at most {per_s[0.5] * periods * cfg.T_c:.0f} / "
        f"{per_s[1.0] * periods * cfg.T_c:.0f} robots of 20 in {periods} control periods ({periods * cfg.T_c:g} s) at "
        "gamma 0.5 / 1 (two lanes side by side could pass up to twice that, where the robots of one lane do not also "
        "hold the other's). The paper's "
        f"condition (12) keeps up from d = r_s + 2 T_c eta v / (m gamma) = r_s + {coef['paper']:g} v / gamma "
        f"({len(dev['paper'])} pairs within {err['paper']:.1e} m), {coef['sampled'] / coef['paper']:.1f} times closer"
        + (
            f", and its rows stop at r_v: the follower {lost['leader_speed'].iloc[0]:g} m/s behind at gamma "
            f"{lost['gamma'].iloc[0]:g} is not held and closes to {lost['distance'].iloc[0]:.2f} m."
            if len(lost)
            else "."
        ),
        "* **Two ideal lanes.** Two lanes through the opening that do not hold each other, formed at no cost, each "
        "at the constant spacing d that passes the most (robot k of a lane at (2 m + (k - 1) d) / v with v = "
        "min(v_max, gamma (d - r_s) / 2)), and allowed to end torn, pass at most "
        + "; ".join(
            f"{est[(name, 0.5)]} / {est[(name, 1.0)]} robots of 20 with {name} ({v:.2f} m/s)" for name, v in pushes.items()
        )
        + f" in {periods} periods at gamma 0.5 / 1.",
    ]
    form = pd.read_csv(OUT / "formations.csv")
    lines += [
        "* **Laid out ahead of time, pushing flat out.** 20 robots placed just before the opening (front robot at "
        "x = -1 m), every robot pushing one action unit straight through it for the protocol's 1000 periods: the "
        "fraction passed (fragmented or not), and success (0 when the swarm ends torn):",
        "",
        "| formation | passed at gamma 0.5 / 1 / 5 / 20 | success at gamma 0.5 / 1 / 5 / 20 |",
        "|---|---|---|",
    ]
    g = form.set_index(["formation", "gamma"])
    for name in formations():
        lines.append(
            f"| {name} | {_fmt(g.loc[name]['passed'].loc[list(GAMMAS)])} | {_fmt(g.loc[name]['success'].loc[list(GAMMAS)])} |"
        )
    low = form[form["gamma"] <= 1.0]
    best = low.groupby("gamma")["passed"].max()
    connected = int((low["fragmented"] < 0.5).sum())
    lines += [
        "",
        f"  At gamma 0.5 / 1 the most any of them passes is {_fmt(best.loc[[0.5, 1.0]])}, "
        + (
            "and none ends connected: the robots ahead outrun their followers."
            if connected == 0
            else f"and {connected} of {len(low)} end connected."
        )
        + " This is no proof that no controller can do better (one could hold robots back, or steer them round "
        "each other), but these columns skip the reforming that the protocol's 5 x 4 start needs, and the protocol "
        "counts a swarm that ends torn as 0.",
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
        + f"): it passes x{p['success'].mean()[0.5] / conv['success'].mean()[0.5]:.1f} / "
        f"x{p['success'].mean()[1.0] / conv['success'].mean()[1.0]:.1f} as much at gamma 0.5 / 1 without the "
        "sampled condition's guarantee, and collides from gamma 5.",
        "",
    ]
    return lines


def target_lines() -> list[str]:
    """The targets section's sentence on the two targets below gamma 2, from the ceiling's rows and the evaluation's."""
    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.config import SwarmConfig
    from swarm_env.control import ControlSpec

    cfg = SwarmConfig.resolve(1)
    unit = ControlSpec().action_scale / cfg.eta
    ideal = {g: 2 * lane_estimate(g, unit, cfg.r_s, 1000 * cfg.T_c) for g in (0.5, 1.0)}
    form = pd.read_csv(OUT / "formations.csv")
    best = form[form["gamma"] <= 1.0].groupby("gamma")["passed"].max()
    ev = pd.read_csv(DOCS / "results" / "rl" / "evaluation" / "evaluation.csv")
    mean = ev.groupby(["controller", "gamma"])["success"].mean()
    top = {g: mean.xs(g, level="gamma").idxmax() for g in (0.5, 1.0)}
    return [
        '* Below gamma 2 the two targets not met run into the following law ("What the filter lets a swarm do below '
        f'gamma 2" above): two ideal lanes pass at most {ideal[0.5]} / {ideal[1.0]} of 20 robots at gamma 0.5 / 1 with '
        "one action unit, formed at no cost and ending torn, and columns laid out before the opening and pushing flat "
        f"out pass {best.loc[0.5]:.2f} / {best.loc[1.0]:.2f}, all torn. IQM >= 0.8 at gamma 1 asks for the ideal lanes' "
        "count in most episodes, from the 5 x 4 start and connected; the margin of 0.3 at gamma 0.5 is "
        f"{0.3 * 20:.0f} robots, against the ideal lanes' {ideal[0.5]}. The best mean success measured here is "
        f"{mean[(top[0.5], 0.5)]:.2f} at gamma 0.5 (`{top[0.5]}`) and {mean[(top[1.0], 1.0)]:.2f} at gamma 1 "
        f"(`{top[1.0]}`).",
    ]
