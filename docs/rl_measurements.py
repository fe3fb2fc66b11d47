"""The measurements docs/rl.md reads beside the training runs and their evaluation (``python
docs/make_rl.py --measure-push`` / ``--measure-horizon`` run them), and the tables and sentences
docs/make_rl.py writes from their rows."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pandas as pd

DOCS = Path(__file__).resolve().parent
RL = DOCS / "results" / "rl"
GAMMAS = (0.5, 1.0, 5.0, 20.0)


#: The pushes along the field of the warm start's motivation (alpha x one action unit, residual).
PUSHES = (0.0, 0.25, 0.5, 0.75, 1.0)


class _Push:
    """base model + alpha x one action unit along the observed field direction (alpha 1: ``field+base``)."""

    residual = True

    def __init__(self, alpha: float) -> None:
        self.alpha = alpha

    def __call__(self, obs):
        return self.alpha * obs[..., 2:4].astype("float64")


def measure_push() -> None:
    """Evaluate base model + alpha x field for every alpha of PUSHES on the protocol's start states."""
    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.evaluation.episodes import evaluate

    out = RL / "push"
    out.mkdir(parents=True, exist_ok=True)
    ctrls = {f"{a:g}": _Push(a) for a in PUSHES}
    df = evaluate(ctrls, task="gap", gammas=GAMMAS, episodes=20, seed=100, progress=False)
    df.to_csv(out / "evaluation.csv", index=False)
    print(f"wrote {out / 'evaluation.csv'}")


#: The horizon measurement: episode lengths (control periods) and gammas (2 added between 1 and 5).
HORIZONS, HORIZON_GAMMAS = (500, 1000, 2000), (0.5, 1.0, 2.0, 5.0, 20.0)
HORIZON_CONTROLLERS = {"ppo-local": str(RL / "gap-ppo-local"), "convoy": "convoy", "field+base": "field+base", "base": "base"}
#: The learned controller of the horizon measurement: PPO correcting the convoy on the local observation.
HORIZON_PPO = "ppo-local"


def measure_horizon() -> None:
    """Evaluate the PPO runs of the local observation and three hand-written controllers with episodes of each of HORIZONS."""
    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.evaluation.episodes import evaluate

    out = RL / "horizon"
    out.mkdir(parents=True, exist_ok=True)
    frames = []
    for steps in HORIZONS:
        df = evaluate(
            HORIZON_CONTROLLERS, task="gap", gammas=HORIZON_GAMMAS, episodes=20, seed=100, max_episode_steps=steps, progress=False
        )
        frames.append(df.assign(steps=steps))
        print(f"{steps} steps done", flush=True)
    pd.concat(frames, ignore_index=True).to_csv(out / "evaluation.csv", index=False)
    print(f"wrote {out / 'evaluation.csv'}")
    measure_crossing()


#: The lone robot's starts (x, y) of the crossing measurement: on the axis and off it.
ALONE_STARTS = ((-2.0, 0.0), (-2.0, 0.3), (-2.0, 0.5))


def _crossing_rows(setting: str, positions, steps: int) -> list[dict]:
    """``convoy`` at every gamma of HORIZON_GAMMAS from each start of ``positions`` (starts, robots, 2):
    for each robot that crosses the opening's strip x in [-0.5, 0.5] m while its episode runs, the
    control periods to reach it and to cross it (first entry to first exit), and the speed of the crossing."""
    import numpy as np

    from swarm_env.config import SwarmConfig
    from swarm_env.evaluation.episodes import evaluation_controllers
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.rollout import controller_actions, rollout
    from swarm_env.tasks import make_task

    (c,) = evaluation_controllers({"convoy": "convoy"})
    config = SwarmConfig.resolve(1)
    starts = np.asarray(positions, dtype=np.float64)
    gammas = np.repeat(np.array(HORIZON_GAMMAS), len(starts))
    pipe = SwarmPipeline(config, make_task("gap", config), batch_size=len(gammas), gamma=gammas, condition="sampled",
                         max_episode_steps=steps)  # fmt: skip
    obs, _ = pipe.reset(positions=np.tile(starts, (len(HORIZON_GAMMAS), 1, 1)))
    xs = []

    def record(r) -> None:
        running = r.active & ~(r.terminated | r.truncated)  # an ended episode's state is the next one's start
        xs.append(np.where(running[:, None], pipe.core.positions[..., 0], np.nan))

    rollout(pipe, controller_actions([c] * len(gammas), pipe.n_robots), steps, rewards=True, observe=True, obs=obs,
            on_step=record, until_done=True)  # fmt: skip
    x = np.array(xs)  # (steps, swarms, robots); NaN once an episode ended
    inside, beyond = x > -0.5, x > 0.5  # a robot beyond the strip has been inside it (1 m is > 25 periods' travel)
    entered, left = inside.argmax(axis=0), beyond.argmax(axis=0)  # the first period of each
    b, i = np.nonzero(beyond.any(axis=0))
    periods = left[b, i] - entered[b, i]
    return pd.DataFrame({"setting": setting, "gamma": gammas[b], "start": b % len(starts), "robot": i,
                         "reach_steps": entered[b, i] + 1, "cross_steps": periods,
                         "speed": 1.0 / (periods * config.T_c)}).to_dict("records")  # fmt: skip


def measure_crossing() -> None:
    """How fast ``convoy`` robots cross the opening: a robot alone (the other 19 parked from x = -40 m
    back) from each of ALONE_STARTS, and the robots of the protocol's 20 start states."""
    import numpy as np

    sys.path.insert(0, str(DOCS.parent))
    from swarm_env.config import SwarmConfig
    from swarm_env.evaluation.episodes import start_states
    from swarm_env.tasks import make_task

    config = SwarmConfig.resolve(1)
    alone = np.zeros((len(ALONE_STARTS), 20, 2))
    alone[:, :, 0] = -40.0 - 1.2 * np.arange(20)
    alone[:, 0] = ALONE_STARTS
    swarm = start_states(config, make_task("gap", config), episodes=20, seed=100)  # the evaluation's
    rows = _crossing_rows("alone", alone, 400) + _crossing_rows("swarm", swarm, 1000)
    out = RL / "horizon" / "crossing.csv"
    pd.DataFrame(rows).to_csv(out, index=False)
    print(f"wrote {out}")


def crossing_lines() -> list[str]:
    """The crossing speeds of ``measure_crossing``, and what they say, from its rows."""
    df = pd.read_csv(RL / "horizon" / "crossing.csv")
    med = df.groupby(["setting", "gamma"])["speed"].median()
    reach = df[(df["setting"] == "alone")].groupby("gamma")["reach_steps"].median()
    gs = " / ".join(f"{g:g}" for g in HORIZON_GAMMAS)

    def speeds(setting: str) -> str:
        return " / ".join(f"{med.get((setting, g), float('nan')):.2f}" for g in HORIZON_GAMMAS)

    n_swarm = len(df[df["setting"] == "swarm"])
    held = med[("alone", HORIZON_GAMMAS[0])] >= 3 * med[("swarm", HORIZON_GAMMAS[0])]
    return [
        f"* How fast `convoy` robots cross the opening (x from -0.5 to 0.5 m; `--measure-horizon` also writes "
        f"`horizon/crossing.csv`): a robot alone (the other 19 parked from x = -40 m back; from (-2, 0), (-2, 0.3) and "
        f"(-2, 0.5) m) at a median {speeds('alone')} m/s at gamma {gs}, reaching the strip from x = -2 m after "
        + " / ".join(f"{reach.get(g, float('nan')):.0f}" for g in HORIZON_GAMMAS)
        + f" control periods; the robots of the 20 start states that cross within 1000 steps ({n_swarm} crossings "
        f"at all gammas) at a median {speeds('swarm')} m/s"
        + (
            ": the wall ends' rows slow a robot's approach, but below gamma 2 it is the rows between robots that hold "
            "the swarm at the opening."
            if held
            else "."
        ),
    ]


def horizon_lines() -> list[str]:
    """Mean success against the episode length (how fast each controller gets the swarm through at each
    gamma), and what it says, every number from the rows of ``measure_horizon``."""
    df = pd.read_csv(RL / "horizon" / "evaluation.csv")
    hp = HORIZON_PPO
    succ = df.groupby(["controller", "gamma", "steps"])["success"].mean()
    frag = df.groupby(["controller", "gamma", "steps"])["fragmented"].mean()
    n_runs = df[df["controller"] == hp]["run"].nunique()
    head = " / ".join(str(n) for n in HORIZONS)
    lines = [
        f"The same start states with episodes of {head} control periods, gamma 2 added "
        f"(`python docs/make_rl.py --measure-horizon`; `{hp}`: its {n_runs} runs):",
        "",
        f"| controller | gamma | mean success after {head} steps | fragmented after {HORIZONS[-1]} |",
        "|---|---|---|---|",
    ]
    for c in HORIZON_CONTROLLERS:
        for g in HORIZON_GAMMAS:
            s_ = " / ".join(f"{succ.get((c, g, n), float('nan')):.2f}" for n in HORIZONS)
            lines.append(f"| {c} | {g:g} | {s_} | {frag.get((c, g, HORIZONS[-1]), float('nan')):.0%} |")
    ev = pd.read_csv(RL / "evaluation" / "evaluation.csv")
    same = ev[ev["controller"].isin(list(HORIZON_CONTROLLERS))].groupby(["controller", "gamma"])["success"].mean()
    here = succ.xs(1000, level="steps")
    agree = len(same) > 0 and all(abs(here.get(k, float("nan")) - v) < 1e-9 for k, v in same.items())
    low = [g for g in HORIZON_GAMMAS if g <= 2]
    best_1 = max(HORIZON_CONTROLLERS, key=lambda c: succ.get((c, 1.0, 1000), 0.0))
    growth = [(a, b, succ[(hp, b, 1000)] / succ[(hp, a, 1000)]) for a, b in itertools.pairwise(low)]
    ratios = ", ".join(f"x{r:.1f} from gamma {a:g} to {b:g}" for a, b, r in growth)
    reading = (  # the reading only where the rows bear it out: success about doubling with each doubling of gamma
        ": below gamma 2 the swarm passes about as fast as gamma lets its robots close on each other and on the wall "
        "ends (the sampled condition lets a pair's margin over the safe distance shrink by at most the fraction "
        "gamma x T_c per control period, the discrete counterpart of the pole at -gamma of eq. 18)"
        if all(1.6 <= r <= 2.5 for _, _, r in growth)
        else " (not in proportion to gamma)"
    )
    stall = [g for g in (5.0, 20.0) if abs(succ[("convoy", g, 2000)] - succ[("convoy", g, 500)]) < 0.02]
    fb = " / ".join(f"{succ[('field+base', 1.0, n)]:.2f}" for n in HORIZONS)
    torn_fb = " / ".join(f"{frag[('field+base', 1.0, n)]:.0%}" for n in HORIZONS)
    lines += [
        "",
        f"* After 1000 steps (the protocol's episodes; "
        f"{'the same means as the evaluation above' if agree else 'NOT the means of the evaluation above: rerun both'}) "
        f"`{hp}`'s success grows {ratios}{reading}. It reaches "
        f"{succ[(hp, 2.0, 1000)]:.2f} at gamma 2 in 1000 steps, and {succ[(hp, 1.0, 2000)]:.2f} at gamma 1 / "
        f"{succ[(hp, 0.5, 2000)]:.2f} at gamma 0.5 in 2000. Of the controllers here (all on the local "
        "observation), the target of 0.8 at gamma 1 within 1000 steps asks "
        f"for {0.8 / succ[(best_1, 1.0, 1000)]:.1f} times the success of the best controller here at that gamma and "
        f"length (`{best_1}`, {succ[(best_1, 1.0, 1000)]:.2f}).",
        "* The convoy alone, after 500 / 2000 steps: "
        + ", ".join(f"{succ[('convoy', g, 500)]:.2f} / {succ[('convoy', g, 2000)]:.2f} at gamma {g:g}" for g in (5.0, 20.0))
        + (f" (it stalls at gamma {' and '.join(f'{g:g}' for g in stall)})" if stall else "")
        + f", where `{hp}`'s correction of it reaches {succ[(hp, 5.0, 2000)]:.2f} / {succ[(hp, 20.0, 2000)]:.2f} after "
        f"2000 steps. `field+base` at gamma 1: {fb} after {head} steps, its episodes torn at those ends {torn_fb}.",
    ]
    return lines


def push_table() -> list[str]:
    """Success and fragmentation of base model + alpha x field: the valley the warm start steps over."""
    df = pd.read_csv(RL / "push" / "evaluation.csv", dtype={"controller": str})
    g = df.groupby(["controller", "gamma"])
    succ, frag = g["success"].mean(), g["fragmented"].mean()
    lines = [
        "| push alpha | mean success at gamma 0.5 / 1 / 5 / 20 | episodes fragmented at gamma 0.5 / 1 / 5 / 20 |",
        "|---|---|---|",
    ]
    for a in pd.unique(df["controller"]):
        s_ = " / ".join(f"{succ.get((a, g_), float('nan')):.2f}" for g_ in GAMMAS)
        f_ = " / ".join(f"{frag.get((a, g_), float('nan')):.0%}" for g_ in GAMMAS)
        lines.append(f"| {a} | {s_} | {f_} |")
    return lines
