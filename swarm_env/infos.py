"""Batched infos: what a step reports per swarm and per robot, and the safety filter's report in that form."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["STATE_KEYS", "BatchInfo", "cbf_info", "merge_reports", "robot_cost"]

#: Per-swarm infos that describe the state (not the step): after an auto-reset they are the new episode's.
STATE_KEYS = ("min_distance", "collisions", "time")

_STATUS_NAMES = {0: "unconstrained", 1: "optimal", 2: "relaxed", -1: "solver_error"}


@dataclass
class BatchInfo:
    """Batched infos: ``swarm`` holds arrays (batch,), ``robot`` arrays (batch, robots, ...).

    Both may hold a nested dict under ``"cbf"`` (the filter's report, after a step with a filter).
    Front ends slice them: :meth:`agent` for one robot (PettingZoo, SB3 slots), :meth:`swarm_view`
    for one swarm (Gymnasium). Where both hold a key (``cost``: each robot's, and the swarm's sum),
    the flat views give the per-robot entry: a robot's dict holds its own cost, a swarm's view the
    (robots,) array.
    """

    swarm: dict[str, Any] = field(default_factory=dict)
    robot: dict[str, Any] = field(default_factory=dict)

    def agent(self, b: int, i: int) -> dict[str, Any]:
        """Robot i of swarm b as a flat dict of Python scalars and small arrays."""
        return self.agents(b)[i]

    def agents(self, b: int) -> list[dict[str, Any]]:
        """Every robot of swarm b as :meth:`agent` gives it; each array is converted once per swarm."""
        shared = {k: v[b].item() for k, v in self.swarm.items() if k != "cbf"}
        per_robot = {k: _rows(v[b]) for k, v in self.robot.items() if k != "cbf"}
        n = len(next(iter(per_robot.values()))) if per_robot else 0
        cbf = {k: _rows(v[b]) for k, v in self.robot.get("cbf", {}).items()}
        if cbf:
            cbf["status"] = [_STATUS_NAMES.get(int(c), "solver_error") for c in cbf["status"]]
            n = len(cbf["status"])
        # each robot's dict is its row of values zipped with the keys: one zip per robot, the arrays
        # converted once per swarm, instead of a lookup per key and robot
        keys, rows = list(per_robot), list(zip(*per_robot.values())) if per_robot else [()] * n
        cbf_keys, cbf_rows = list(cbf), list(zip(*cbf.values())) if cbf else []
        out = []
        for i in range(n):
            info = dict(shared)
            info.update(zip(keys, rows[i]))
            if cbf:
                info["cbf"] = dict(zip(cbf_keys, cbf_rows[i]))
            out.append(info)
        return out

    def robot_slots(self, report_keys: dict[str, str] | None = None) -> list[dict[str, Any]]:
        """Every robot of every swarm (swarm-major) as a flat dict: the swarm's values and the robot's
        of :meth:`agents`, without the nested filter report; ``report_keys`` maps entries of the
        robots' report to the names they take in the dict (e.g. ``{"fallback": "cbf_fallback"}``).

        Each array is converted once for the whole batch and each robot's dict is its swarm's shared
        dict copied and updated with the robot's row: the SB3 front end builds one dict per slot and
        step, so this is the cheap way to build them."""
        report = self.robot.get("cbf", {})
        arrays = {k: v for k, v in self.robot.items() if k != "cbf"}
        arrays.update({name: report[key] for key, name in (report_keys or {}).items() if key in report})
        if not arrays:
            return []
        b, n = next(iter(arrays.values())).shape[:2]
        per_robot = {k: _flat_rows(v) for k, v in arrays.items()}
        shared = {k: v.tolist() for k, v in self.swarm.items() if k != "cbf"}
        shared_rows = list(zip(*shared.values())) if shared else [()] * b
        keys = [*shared, *per_robot]  # a robot's own value wins a name both have, as in agents()
        rows = list(zip(*per_robot.values()))
        return [dict(zip(keys, shared_rows[k // n] + rows[k])) for k in range(b * n)]

    def take_from(self, fresh: BatchInfo, mask: NDArray[np.bool_]) -> None:
        """Overwrite the state entries of the swarms in ``mask`` with ``fresh`` ones (after an auto-reset,
        infos must describe the new episode's first state, like the observation)."""
        for mine, theirs in ((self.swarm, fresh.swarm), (self.robot, fresh.robot)):
            for key, value in theirs.items():
                mine[key][mask] = value[mask]

    def swarm_view(self, b: int) -> dict[str, Any]:
        """Swarm b: per-swarm values as scalars, per-robot values as arrays (robots, ...)."""
        views = self.swarm_views()
        return views[b] if views else {}

    def swarm_views(self) -> list[dict[str, Any]]:
        """:meth:`swarm_view` of every swarm, each array converted once for the whole batch (the SB3
        swarm slots build one dict per swarm and step): a swarm's arrays are rows of one fresh copy."""
        top = _swarm_dicts({k: v for k, v in self.swarm.items() if k != "cbf"},
                           {k: v for k, v in self.robot.items() if k != "cbf"})  # fmt: skip
        if "cbf" in self.swarm or "cbf" in self.robot:
            for out, cbf in zip(top, _swarm_dicts(self.swarm.get("cbf", {}), self.robot.get("cbf", {})), strict=True):
                out["cbf"] = cbf
        return top


def robot_cost(core: Any, obstacle_distance: float | None = None) -> NDArray[np.float64]:
    """The safety cost of every robot at the core's state, (batch, robots) float64, in the
    Safety-Gymnasium convention (a number per agent and step, 0 when safe):

        cost_i = #{j != i : ||x_ij|| < r_s - COLLISION_TOL} + [min over obstacles of d_o(x_i) < r_o - COLLISION_TOL]

    with d_o the signed distance to an obstacle and r_o = ``obstacle_distance`` (default r_s / 2,
    the distance the safety filter keeps from obstacles). The pair term is the count the collision
    reward uses (:data:`swarm_env.core.COLLISION_TOL`: a pair the filter holds on r_s up to
    round-off costs nothing), so a swarm's cost sums to 2 x ``collisions`` plus its obstacle contacts.
    """
    from swarm_env.base_model import nearest_obstacles
    from swarm_env.core import COLLISION_TOL
    from swarm_env.tasks.builtin import _neighbour_terms  # the collision reward's per-robot count

    cfg = core.config
    cost = _neighbour_terms(core)[2].astype(np.float64)
    if not cfg.obstacles:
        return cost
    limit = (cfg.r_s / 2 if obstacle_distance is None else float(obstacle_distance)) - COLLISION_TOL
    _, distance, _ = nearest_obstacles(core)  # the signed distance to the nearest obstacle, once per state
    return cost + (distance < limit)


def _swarm_dicts(swarm: dict[str, NDArray[Any]], robot: dict[str, NDArray[Any]]) -> list[dict[str, Any]]:
    """One dict per swarm: the (batch,) values as Python scalars, the (batch, robots, ...) ones as rows of a copy."""
    scalars = {k: v.tolist() for k, v in swarm.items()}
    arrays = {k: v.copy() for k, v in robot.items()}
    keys, columns = [*scalars, *arrays], [*scalars.values(), *arrays.values()]
    return [dict(zip(keys, row)) for row in zip(*columns)]


def _rows(value: NDArray[Any]) -> list[Any]:
    """Per-robot entries of one swarm's array: Python scalars for (robots,), array rows (copies) otherwise."""
    return value.tolist() if value.ndim == 1 else list(value.copy())


def _flat_rows(value: NDArray[Any]) -> list[Any]:
    """:func:`_rows` of a whole batch (batch, robots, ...), swarm-major."""
    flat = value.reshape(value.shape[0] * value.shape[1], *value.shape[2:])
    return flat.tolist() if flat.ndim == 1 else list(flat.copy())


def merge_reports(parts: list[tuple[NDArray[np.bool_], Any]], n: int) -> Any:
    """One CBFReport over the filtered swarms from the reports of several filters (one per condition)."""
    import dataclasses

    first = parts[0][1]
    merged: dict[str, Any] = {}
    for f in dataclasses.fields(first):
        values = [getattr(rep, f.name) for _, rep in parts]
        if values[0] is None:
            merged[f.name] = None
            continue
        out = np.empty((n, *values[0].shape[1:]), dtype=values[0].dtype)
        for (mask, _), v in zip(parts, values):
            out[mask] = v
        merged[f.name] = out
    return type(first)(**merged)


def cbf_info(tr: Any, n_robots: int, action_scale: float) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(per-swarm, per-robot) filter report of a step (a :class:`~swarm_env.tasks.Transition`); swarms
    without the filter report the identity. None when no swarm was filtered."""
    if tr.report is None:
        return None
    rep, on = tr.report, tr.filtered
    B, N = len(on), n_robots
    robot: dict[str, Any] = {
        "u_nominal": tr.u_nominal.copy(),
        "u_safe": tr.u_nominal.copy(),
        "n_active": np.zeros((B, N), dtype=np.int64),
        "n_constraints": np.zeros((B, N), dtype=np.int64),
        "min_h": np.full((B, N), np.inf),
        "feasible": np.ones((B, N), dtype=np.bool_),
        "fallback": np.zeros((B, N), dtype=np.bool_),
        "status": np.zeros((B, N), dtype=np.int8),
        "unsafe": np.zeros((B, N), dtype=np.bool_),
    }
    for key in ("u_safe", "n_active", "n_constraints", "min_h", "feasible", "fallback", "status", "unsafe"):
        robot[key][on] = getattr(rep, key)
    robot["intervention"] = np.linalg.norm(robot["u_safe"] - robot["u_nominal"], axis=-1) / action_scale
    swarm = {
        "filtered": on.copy(),
        "feasible_fraction": robot["feasible"].mean(axis=1),
        "fallback_count": robot["fallback"].sum(axis=1).astype(np.int64),
        "mean_intervention": robot["intervention"].mean(axis=1),
        "unsafe_count": robot["unsafe"].sum(axis=1).astype(np.int64),
    }
    return swarm, robot
