"""Three privileged references for the gap task below gamma 2, on the protocol's own 20 start states
(``python docs/make_rl.py --measure-ceiling`` runs them, with docs/rl_ceiling.py's measurements, into
docs/results/rl/ceiling/planner.csv), and the sentences docs/make_rl.py writes from their rows.

They read positions from the state that no policy here observes (a robot observes its velocity, the
field's direction, its eight nearest neighbours within r_v and the nearest obstacle point, not its own
position nor the others'): ``lanes`` each robot's own, ``planner`` and ``row`` every robot's. All go
through the same sampled filter as every controller of docs/rl.md:

* **lanes**: every robot pushes along +x and towards the lane of its start side (y = +-offset, one
  run per offset of LANES), a = clip((1, y_lane - y), -1, 1): the whole action box, for the whole
  episode. It reads each robot's own position. The passing robots run on along +x, past the source,
  so the swarm ends torn: what passes when nothing is held back for connectivity.
* **planner**: reads every robot's position, and plans a passage that tears the swarm and joins it
  again before the episode ends (success counts the last step). Each side's robots push along its lane
  (the unit vector along (1, 2 (y_lane - y))); those that pass take slots on an arc of radius ``R``
  about the exit (at most ``len(angles)`` a side; any robot that passes beyond those stops where it is). At ``t_end`` (per
  gamma) each side's two robots nearest its lane's entrance that have no slot are sent on: the first of
  them to pass takes an inner link, the second a bridge just past the clearance line; the others stop,
  and ``wait`` s later close up to ``hold`` before the opening. So at most ``len(angles) + 2`` robots a
  side take a slot. Its constants were tuned by hand on these start states: an optimistic reference for this
  plan, not a bound on what a plan can do.
* **row** (:class:`RowPlan`): lanes, then each robot that passes climbs a corridor along the back of the
  wall and docks sideways into the farthest free slot of a row behind it; the robots left over make a
  bridge. Tuned by hand for gamma 1 on these start states.
The row plan as a rule each robot follows alone, from its own observation and its own position, is
:class:`swarm_env.policies.DockPolicy` (``dock`` in the evaluation).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # the package of this checkout
OUT = DOCS / "results" / "rl" / "ceiling"
GAMMAS = (0.5, 1.0)
EPISODES, SEED = 20, 100  # the protocol's evaluation starts (docs/rl.md)

#: The planner's constants (m, s, degrees): lanes, the exit point the arc is centred on, the arc, the
#: inner link, the bridge, when the last robots are sent on, how long the others wait, where they close up.
PLAN = {
    "lane": 0.5,
    "exit": 1.1,
    "R": 2.0,
    "angles": (53.0, 90.0, 16.0),
    "link": (45.0, 1.2),
    "bridge": 1.03,
    "t_end": {0.5: 12.5, 1.0: 7.5},
    "wait": 2.0,
    "hold": -0.4,
    "gain": 3.0,
    "lead": 0.3,
}
LINK, BRIDGE, STAY, FREE = -1, -2, -3, -4  # slot codes besides the arc's 0, 1, ... (FREE: none yet)


def _clip_norm(a: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return np.where(n > 1, a / np.maximum(n, 1e-12), a)


class Planner:
    """The plan of the module docstring for a batch of swarms; ``act()`` is called once per control period."""

    def __init__(self, pipe, starts: np.ndarray, gammas: np.ndarray) -> None:
        self.pipe, self.p = pipe, PLAN
        unknown = sorted({float(g) for g in gammas} - set(PLAN["t_end"]))
        if unknown:
            raise ValueError(f"the planner has no t_end for gamma {unknown} (PLAN['t_end'] has {sorted(PLAN['t_end'])})")
        self.t_end = np.array([PLAN["t_end"][float(g)] for g in gammas])
        self.side = np.where(starts[..., 1] >= 0, 1.0, -1.0)
        self.side_index = (self.side > 0).astype(int)
        b, n = starts.shape[:2]
        self.slot = np.full((b, n), FREE)
        self.next_arc = np.zeros((b, 2), int)
        self.late = np.zeros((b, 2), int)  # late robots assigned per side: 0 -> LINK, 1 -> BRIDGE
        self.sent = np.zeros((b, n), bool)  # sent on at t_end
        self.ended = np.zeros(b, bool)  # the swarms whose t_end has come
        self.step = 0

    def _assign(self, x: np.ndarray, through: np.ndarray, end: np.ndarray) -> None:
        p, slot = self.p, self.slot
        for b, i in zip(*np.nonzero(through & (x[..., 0] > p["bridge"]) & (slot == FREE)), strict=True):
            s = self.side_index[b, i]
            if end[b] and self.sent[b, i] and self.late[b, s] < 2:  # the late slots: only robots sent on
                slot[b, i] = (LINK, BRIDGE)[self.late[b, s]]
                self.late[b, s] += 1
            elif self.next_arc[b, s] < len(p["angles"]):
                slot[b, i] = self.next_arc[b, s]
                self.next_arc[b, s] += 1
            else:
                slot[b, i] = STAY

    def _send_on(self, x: np.ndarray, swarms: np.ndarray) -> None:
        """At t_end: each side's two robots nearest its lane's entrance that have no slot yet go on (a robot
        already through the opening but not yet past the bridge's line among them)."""
        free = self.slot == FREE
        d = np.hypot(x[..., 0], x[..., 1] - self.side * self.p["lane"])
        for b in np.nonzero(swarms)[0]:
            for s in (0, 1):
                idx = np.nonzero((self.side_index[b] == s) & free[b])[0]
                self.sent[b, idx[np.argsort(d[b, idx])[:2]]] = True

    def act(self, _obs=None) -> np.ndarray:
        p, x = self.p, self.pipe.core.positions
        time = self.step * self.pipe.config.T_c
        self.step += 1
        through = self.pipe.task.through
        through = np.zeros(x.shape[:2], bool) if through is None else through
        end = time >= self.t_end
        self._send_on(x, end & ~self.ended)
        self.ended |= end
        self._assign(x, through, end)
        lane = self.side * p["lane"]
        a = np.stack([np.ones_like(lane), 2.0 * (lane - x[..., 1])], -1)
        a /= np.linalg.norm(a, axis=-1, keepdims=True)
        # after t_end the others stop, then (wait s later) close up before the opening
        hold = end[:, None] & ~through & ~self.sent & (self.slot == FREE)
        close = _clip_norm(p["gain"] * (np.stack([np.full_like(lane, p["hold"]), lane], -1) - x))
        close = np.where((time >= self.t_end + p["wait"])[:, None, None], close, 0.0)
        a = np.where(hold[..., None], close, a)
        slot = self.slot
        arc = np.deg2rad(np.asarray(p["angles"]))[np.clip(slot, 0, len(p["angles"]) - 1)]
        angle = np.where(slot == LINK, np.deg2rad(p["link"][0]), arc)
        radius = np.where(slot == LINK, p["link"][1], p["R"])
        tx = np.where(slot == BRIDGE, p["bridge"], p["exit"] + radius * np.cos(angle))
        ty = np.where(slot == BRIDGE, lane, self.side * (p["lane"] + radius * np.sin(angle)))
        w = _clip_norm(p["gain"] * (np.stack([tx, ty], -1) - x))
        out = ((slot >= 0) | (slot == LINK)) & (x[..., 0] < p["exit"] + p["lead"])  # clear the exit first
        w = np.where(out[..., None], np.array([1.0, 0.0]), w)
        w = np.where((slot == STAY)[..., None], 0.0, w)
        return np.where((slot >= STAY)[..., None], w, a)


#: The row plan's constants (m): lanes, the corridor along the back of the wall, the row of docking
#: slots (x, the first slot's |y|, their spacing, how many a side), the bridge, and the slow-down near
#: the wall ends (the x-push of a queued robot within ``slow_x`` of the wall and off the lanes).
ROW = {
    "lane": 0.6,
    "corridor": 0.55,
    "row_x": 2.6,
    "row_y": 0.7,
    "row_dy": 1.4,
    "slots": 8,
    "bridge": (1.15, 0.45),
    "gain": 3.0,
    "slow": 0.3,
    "slow_x": -1.0,
    "slow_y": 0.75,
}


class RowPlan:
    """The ``row`` plan: lanes through the opening, then each robot that passes climbs a corridor along
    the back of the wall to its slot's height and docks sideways (+x) into a row of slots behind the
    wall, the farthest free slot first, so that it never closes on a robot straight ahead: the robot
    already docked is beside it. Each side's robots beyond its ``slots`` go to a bridge just past the
    clearance line, which keeps the ones still queueing connected through the opening."""

    def __init__(self, pipe, starts: np.ndarray, gammas: np.ndarray) -> None:
        b, n = starts.shape[:2]
        self.pipe, self.p = pipe, ROW
        self.side = np.where(starts[..., 1] >= 0, 1.0, -1.0)
        self.given = np.zeros((b, 2), int)  # slots given per side
        self.slot = np.full((b, n), -1)  # -1: none; 0 .. slots - 1: the row (height index); slots ..: the bridge
        self.docking = np.zeros((b, n), bool)  # at its slot's height: moving +x into it

    def act(self, _obs=None) -> np.ndarray:
        p, x = self.p, self.pipe.core.positions
        through = self.pipe.task.through
        through = np.zeros(x.shape[:2], bool) if through is None else through
        for b, i in zip(*np.nonzero(through & (self.slot < 0) & (x[..., 0] > 0.3)), strict=True):
            s = int(self.side[b, i] > 0)
            k = self.given[b, s]
            self.slot[b, i] = p["slots"] - 1 - k if k < p["slots"] else k
            self.given[b, s] += 1
        y = x[..., 1]
        push = np.where((x[..., 0] > p["slow_x"]) & (np.abs(y) > p["slow_y"]), p["slow"], 1.0)
        a = np.clip(np.stack([push, self.side * p["lane"] - y], -1), -1.0, 1.0)
        row = (self.slot >= 0) & (self.slot < p["slots"])
        ys = self.side * (p["row_y"] + p["row_dy"] * np.clip(self.slot, 0, None))
        self.docking |= row & (np.abs(y - ys) < 0.15)
        climb = np.stack([np.full_like(ys, p["corridor"]), ys], -1)
        dock = np.stack([np.full_like(ys, p["row_x"]), ys], -1)
        bridge = np.stack([np.full_like(ys, p["bridge"][0]), self.side * p["bridge"][1]], -1)
        target = np.where(self.docking[..., None], dock, climb)
        target = np.where((self.slot >= p["slots"])[..., None], bridge, target)
        w = np.clip(p["gain"] * (target - x), -1.0, 1.0)
        return np.where((self.slot >= 0)[..., None], w, a)


#: The lanes' offsets from the axis (m): the free opening for robot centres ends at 0.6 m; a lane
#: beyond it runs along the wall ends.
LANES = (0.35, 0.5, 0.6, 0.7, 0.8)


def _lanes(offset: float):
    def make(pipe, starts: np.ndarray, gammas: np.ndarray):
        lane = np.where(starts[..., 1] >= 0, 1.0, -1.0) * offset

        def act(_obs=None) -> np.ndarray:
            y = pipe.core.positions[..., 1]
            return np.clip(np.stack([np.ones_like(y), lane - y], -1), -1.0, 1.0)

        return act

    return make


def _rows(name: str, make, **columns) -> list[dict]:
    from swarm_env.config import SwarmConfig
    from swarm_env.evaluation.episodes import start_states
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.rollout import EpisodeStats, rollout
    from swarm_env.tasks import make_task

    config = SwarmConfig.resolve(1)
    task = make_task("gap", config)
    starts = np.repeat(start_states(config, task, episodes=EPISODES, seed=SEED), len(GAMMAS), axis=0)
    gammas = np.tile(np.array(GAMMAS), EPISODES)
    pipe = SwarmPipeline(config, task, batch_size=len(starts), gamma=gammas, condition="sampled", max_episode_steps=1000)
    obs, infos = pipe.reset(positions=starts)
    stats = EpisodeStats(pipe.batch_size)
    stats.reset(None, infos.swarm["min_distance"])
    passed = np.zeros(len(starts))

    def record(r) -> None:
        stats.update(r.rewards, r.infos, r.active)
        passed[r.active] = np.asarray(r.infos.swarm["passed"])[r.active]  # an ended episode keeps its last step

    rollout(pipe, make(pipe, starts, gammas), 1000, rewards=True, observe=True, obs=obs, on_step=record, until_done=True)
    rows = []
    for b, gamma in enumerate(gammas):
        ep = stats.summary(b)
        keys = ("success", "fragmented", "collisions", "min_distance", "interventions")
        rows.append(
            {
                "controller": name,
                **columns,
                "gamma": gamma,
                "episode": b // len(GAMMAS),
                "passed": passed[b],
                **{k: ep[k] for k in keys},
            }
        )
    return rows


def measure_planner() -> None:
    """Run the references into OUT / planner.csv."""
    OUT.mkdir(parents=True, exist_ok=True)
    rows = [row for y in LANES for row in _rows("lanes", _lanes(y), lane=y)]
    rows += _rows("planner", lambda pipe, starts, gammas: Planner(pipe, starts, gammas).act, lane=PLAN["lane"])
    rows += _rows("row", lambda pipe, starts, gammas: RowPlan(pipe, starts, gammas).act, lane=ROW["lane"])
    pd.DataFrame(rows).to_csv(OUT / "planner.csv", index=False)
    print(f"wrote {OUT}/planner.csv")


def planner_table():
    """planner.csv per (controller, lane, gamma): the means, the IQM of passed and of success; and the episode count."""
    from swarm_env.evaluation.stats import iqm

    df = pd.read_csv(OUT / "planner.csv")
    g = df.groupby(["controller", "lane", "gamma"])
    return g.mean(numeric_only=True), g["passed"].apply(iqm), g["success"].apply(iqm), df["episode"].nunique()


def _per_gamma(values) -> str:
    return " / ".join(f"{v:.2f}" for v in values)


def planner_lines() -> list[str]:
    """The ceiling section's bullet on the two privileged references, every number from planner.csv."""
    from swarm_env.config import SwarmConfig
    from swarm_env.tasks.gap import GapTask

    free_half = GapTask().gap / 2 - SwarmConfig.resolve(1).r_s / 2
    mean, passed_iqm, success_iqm, episodes = planner_table()
    lanes, plan, row = mean.loc["lanes"], mean.loc[("planner", PLAN["lane"])], mean.loc[("row", ROW["lane"])]
    at = " / ".join(f"{g:g}" for g in GAMMAS)
    lines = [
        f"* **Privileged references** on the protocol's {episodes} start states (`planner.csv`, docs/rl_planner.py). "
        "They read positions that a policy on the local observation lacks (a robot sees its velocity, the field's "
        "direction, its eight nearest neighbours within r_v and the nearest obstacle point, not where it is; the "
        "situation entries that `dock` and the default training read add its own position and its swarm's clock): "
        "`lanes` each robot's own, `planner` and `row` every robot's.",
        "  * `lanes`: every robot pushes along +x and towards its start side's lane, a = clip((1, y_lane - y), "
        "-1, 1), the whole action box for the whole episode, holding nothing back; the robots that passed run "
        f"on along +x, past the source. Where the lanes run matters (the free opening for robot centres ends "
        f"{free_half:g} m from the axis):",
        "",
        f"    | lane offset (m) | passed at gamma {at} | IQM passed at gamma {at} | episodes torn |",
        "    |---|---|---|---|",
    ]
    for y in LANES:
        at_y = lanes.loc[y]
        iqm_y = [passed_iqm.loc[("lanes", y, g)] for g in GAMMAS]
        lines.append(
            f"    | {y:g} | {_per_gamma(at_y.loc[list(GAMMAS), 'passed'])} | {_per_gamma(iqm_y)} | "
            f"{100 * at_y['fragmented'].mean():.0f} % |"
        )
    t_end = " / ".join(f"{PLAN['t_end'][g]:g}" for g in GAMMAS)
    coll = int(pd.read_csv(OUT / "planner.csv")["collisions"].sum())
    n_arc = len(PLAN["angles"])
    lines += [
        "",
        f"  * `planner`: reads every robot's position, and plans a passage that tears the swarm and joins it again "
        f"before the end (success counts the last step). Each side pushes along its lane, {PLAN['lane']:g} m "
        f"off the axis; the robots that pass take the {n_arc} slots of an arc about the exit; at t = {t_end} s "
        f"(gamma {at}) each side's two robots nearest the opening are sent on, to a link and a bridge just "
        "behind it, and the others stop, then close up before the opening. Success "
        f"{_per_gamma(plan.loc[list(GAMMAS), 'success'])} at gamma {at} (IQM "
        f"{_per_gamma(success_iqm.loc['planner', PLAN['lane']].loc[list(GAMMAS)])}; torn "
        + " / ".join(f"{100 * plan.loc[g, 'fragmented']:.0f}" for g in GAMMAS)
        + f" %), {coll} collisions in all of planner.csv; by design at most {2 * (n_arc + 2)} of the 20 robots "
        "take a slot (any other that passes stops where it is). Its constants were tuned by hand on these very "
        "start states: an optimistic reference for this plan, not a bound on what a plan can do.",
        f"  * `row`: reads every robot's position. Each side pushes along its lane, {ROW['lane']:g} m off the axis; "
        "each robot that passes climbs a corridor along the back of the wall to the farthest free slot of a row "
        f"behind it ({ROW['slots']} a side, {ROW['row_dy']:g} m apart, {ROW['row_x']:g} m behind the wall) and "
        "docks sideways into it, so that it never closes on a robot straight ahead; the robots left over "
        "go to a bridge just behind the opening, which keeps the queue connected through it. Success "
        f"{_per_gamma(row.loc[list(GAMMAS), 'success'])} at gamma {at} (IQM "
        f"{_per_gamma(success_iqm.loc['row', ROW['lane']].loc[list(GAMMAS)])}; torn "
        + " / ".join(f"{100 * row.loc[g, 'fragmented']:.0f}" for g in GAMMAS)
        + " %). Tuned by hand for gamma 1 on these start states.",
        "",
    ]
    return lines
