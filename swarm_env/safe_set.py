"""The safe set the CBF filter's guarantee starts from, and a check that a state lies in it.

Under the zero-order hold the core integrates, a robot that stops applying input slides from x to
its coasting point x + (m/eta) v. A state is **safe** for the ``"sampled"`` condition when

* every pair's coasting segment [x_ij, x_ij + (m/eta) v_ij] (x_ij = x_j - x_i, v_ij = v_j - v_i)
  stays outside the r_s disc: the pair stays at least r_s apart even if both robots coast;
* every robot's own coasting segment [x_i, x_i + (m/eta) v_i] stays outside every (solid) obstacle.

For the ``"paper"`` condition the set is the paper's {h >= 0} of eq. (9), h = ||x_ij|| +
(v_ij . x_ij / ||x_ij||) T_c - r_s, and no robot inside an obstacle. At rest both are "every pair at
least r_s apart, no robot inside an obstacle". From inside its set the filter keeps every pair at
least r_s apart (the sampled condition also between samples); from outside it nothing is
guaranteed until the state is back inside: the filter reports such robots (``report.unsafe``) and
brakes them as hard as the actuator box allows.

>>> import numpy as np
>>> from swarm_env import SwarmConfig
>>> cfg = SwarmConfig(n_robots=2)
>>> x = np.array([[[0.0, 0.0], [1.0, 0.0]]])
>>> first_violation(cfg, x, np.zeros_like(x), "sampled") is None  # at rest, 1 m apart
True
>>> v = np.array([[[10.0, 0.0], [-10.0, 0.0]]])  # closing at 20 m/s: they coast 1 m together
>>> print(first_violation(cfg, x, v, "sampled"))
robots 0 and 1 of swarm 0: their coasting segments come within 0 m of each other (r_s = 0.8 m)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.control import check_condition
from swarm_env.neighbours import close_pairs
from swarm_env.obstacles import closest_to_segment, point_on_segment, signed_distance

__all__ = ["TOLERANCE", "Violation", "check_safe_start", "coasting_gap", "first_violation"]

Array = NDArray[np.float64]

#: How far inside the boundary a state may be and still count as safe (m): round-off, not a margin.
TOLERANCE = 1e-9


@dataclass(frozen=True)
class Violation:
    """The first robot (and pair partner, or obstacle) found outside the safe set."""

    swarm: int
    robot: int
    other: int  # the other robot, or -1 - k for obstacle k
    distance: float
    r_s: float
    condition: str

    def __str__(self) -> str:
        if self.other < 0:
            return (
                f"robot {self.robot} of swarm {self.swarm}: its coasting segment comes within {self.distance:.4g} m of "
                f"obstacle {-1 - self.other}, closer than the filter's safe distance to obstacles"
            )
        what = "their coasting segments come within" if self.condition == "sampled" else "eq. (9)'s h puts them at"
        return (
            f"robots {self.robot} and {self.other} of swarm {self.swarm}: {what} {self.distance:.4g} m of each other "
            f"(r_s = {self.r_s:g} m)"
        )


def coasting_gap(p: Array, d: Array) -> Array:
    """Distance from the origin to the segment [p, p + d], over the last axis (2-D points)."""
    c = point_on_segment(p, p + d, np.zeros_like(p))
    return np.sqrt((c * c).sum(-1))  # type: ignore[no-any-return]


def first_violation(
    config: SwarmConfig, positions: Array, velocities: Array | None, condition: str, obstacle_distance: float = 0.0
) -> Violation | None:
    """The first pair or robot of the batch outside the ``condition``'s safe set (see the module
    docstring), or None when every swarm starts inside it. ``obstacle_distance`` is the filter's
    safe distance to obstacles (a robot's radius): a coasting segment must keep it from every
    obstacle, at the segment's point nearest to it (the point the filter's obstacle rows use)."""
    check_condition(condition)
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"positions must have shape (batch, robots, 2), got {pos.shape}")
    vel = np.zeros_like(pos) if velocities is None else np.asarray(velocities, dtype=np.float64)
    if vel.shape != pos.shape:
        raise ValueError(f"velocities must have the shape of positions {pos.shape}, got {vel.shape}")
    tau = config.m / config.eta  # coasting time constant
    speed = float(np.sqrt((vel * vel).sum(-1)).max(initial=0.0))
    reach = config.r_s + (2 * tau * speed if condition == "sampled" else 2 * config.T_c * speed)
    s, i, j = close_pairs(pos, reach)
    p, q = pos[s, j] - pos[s, i], vel[s, j] - vel[s, i]
    if condition == "sampled":
        gap = coasting_gap(p, tau * q)
    else:
        r = np.sqrt((p * p).sum(-1))
        gap = r + (q * p).sum(-1) / np.maximum(r, 1e-300) * config.T_c
    bad = np.flatnonzero(gap < config.r_s - TOLERANCE)
    if bad.size:
        k = bad[0]
        return Violation(int(s[k]), int(i[k]), int(j[k]), float(max(gap[k], 0.0)), config.r_s, condition)
    for o, obstacle in enumerate(config.obstacles):
        # the segment's point nearest to the obstacle, as the filter's obstacle rows take it
        near = closest_to_segment(obstacle, pos, pos + tau * vel) if condition == "sampled" else pos
        d, _ = signed_distance(obstacle, near)
        limit = obstacle_distance - TOLERANCE if condition == "sampled" else 0.0  # the paper's set: not inside
        if np.any(d < limit):
            sw, rb = map(int, np.argwhere(d < limit)[0])
            return Violation(sw, rb, -1 - o, float(d[sw, rb]), config.r_s, condition)
    return None


def check_safe_start(
    config: SwarmConfig,
    filters: dict[str, Any],
    conditions: NDArray[Any],
    filtered: NDArray[np.bool_],
    swarms: NDArray[np.int64],
    positions: Array,
    velocities: Array | None,
) -> None:
    """Refuse (ValueError) a start outside the safe set of a reset swarm's filter condition: ``swarms``
    are the reset swarms' indices in the batch, ``conditions`` and ``filtered`` theirs, ``filters`` the
    pipeline's filter per condition (for its obstacle distance)."""
    for cond in np.unique(conditions[filtered]):
        sel = np.flatnonzero(filtered & (conditions == cond))
        r_o = float(getattr(filters.get(str(cond)), "obstacle_distance", 0.0) or 0.0)
        bad = first_violation(config, positions[sel], None if velocities is None else velocities[sel], str(cond), r_o)
        if bad is not None:
            where = replace(bad, swarm=int(swarms[sel[bad.swarm]]))  # its index in the batch
            raise ValueError(
                f"start state outside the CBF filter's safe set ({where}): "
                "the filter's guarantee starts from a safe state; pass allow_unsafe=True to start there anyway "
                "(the filter then brakes as hard as the actuator box allows and reports the robots as unsafe)"
            )
