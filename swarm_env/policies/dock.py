"""The ``dock`` controller: tear the swarm through the gap and join it again in a row behind the wall.

Below gamma 2 the filter lets a robot close on a neighbour only at gamma (d - r_s) / 2, so a swarm
that keeps connected passes the gap slowly (docs/rl.md, "What the filter lets a swarm do below gamma
2"). :class:`DockPolicy` lets it tear instead: the robots push through the opening in two lanes,
and each one that has passed climbs a corridor along the back of the wall and docks sideways into
the row of slots behind it, so that it never closes on a robot straight ahead; the row and a bridge
at the opening join the swarm again. Each robot follows the rule alone, from its own observation,
with no memory, but it needs where it is: the task must observe the situation entries
(``GapTask(observe_situation=True)``).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.policies.base import ConvoyPolicy, _neighbour_width

__all__ = ["DockPolicy"]

Array = NDArray[np.float64]


def _is_real(value: Any) -> bool:
    """A real number (numpy's too), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _observed_control(obs: NDArray[np.float32]) -> tuple[Array, NDArray[np.bool_]]:
    """Each robot's observed gamma and whether it is behind the filter (obs.shape[:-1] each), from observations
    with the control and the situation entries, or a ValueError saying they are needed."""
    k = _neighbour_width(obs.shape[-1])
    if obs.shape[-1] != 4 + 5 * k + 3 + 3 + 3:
        raise ValueError(
            "DockPolicy reads the control and the situation entries: observations must have 4 + 5 K + 3 + 3 + 3 "
            f"entries per robot (GapTask(observe_situation=True)), got {obs.shape[-1]}"
        )
    ctrl = np.asarray(obs[..., 4 + 5 * k + 3 : 4 + 5 * k + 5], dtype=np.float64)
    return 10.0 ** ctrl[..., 0], ctrl[..., 1] > 0.5


class DockPolicy:
    """Dock in a row behind the gap task's wall where gamma is in ``gammas``, else :class:`ConvoyPolicy`
    (batched; a hand-written controller). ``residual=True`` adds it to the base model.

    Each robot, from its own observation (neighbours within r_v, the control entries, its position
    relative to the opening's centre from the situation entries), with no memory:

    * **before the wall**: one action unit along +x, and towards the lane ``lane`` m off the axis on
      its side, (push, y_lane - y) clipped to the box, the push cut to ``slow`` within ``-slow_x`` m of
      the wall and off the lanes (so that the queue does not press robots against the wall ends), and to 0
      while it gives way: while a robot it sees on its side, nearer that lane by more than ``give_way`` m,
      is alongside it (``alongside[0]`` <= dx <= ``alongside[1]`` along x). The queue then merges into the
      lanes in turn, nearest first, instead of pressing three abreast into the opening, where the filter
      holds all three (``give_way=None``: no giving way);
    * **behind the wall** (x > ``behind``): across to the corridor ``corridor`` m behind the wall, up
      it until it sees a robot docked in the row (x >= ``docked_x``) on its side, then into the slot
      ``row_dy`` m below the lowest docked robot it sees (the farthest slot,
      ``row_y + row_dy (slots - 1)``, while it sees none): slots lie at x = ``row_x``, |y| = ``row_y`` +
      ``row_dy`` k. The corridor is close enough to the row that a robot at a slot's height sees the
      robot docked in the slot above it (sqrt((row_x - corridor)^2 + row_dy^2) < r_v); a robot moving
      into the row (x >= ``docked_x``) takes the slot at its own height. The row has ``slots`` slots a
      side, or fewer where gamma is low: floor(``slot_rate`` x gamma) (gamma observed; at least 1), since
      the filter lets the queue pass about as fast as gamma and a row that has not filled when the
      episode ends leaves the swarm torn (``slot_rate=None``: always ``slots``). A robot that sees the lowest
      slot taken goes to the bridge at (``bridge[0]``, +-``bridge[1]``), which keeps the robots still
      queueing connected through the opening. Targets are reached with gain ``gain``, clipped to the box.

    The geometry is the gap task's default (a 2 m opening at y = 0, 10 m walls, Case 1's robots), tuned
    by hand at gamma 1 on the evaluation protocol's start states (docs/rl.md), the giving way on others
    (start seeds 200 to 1000, 180 episodes: dock fragments 2 of them, 22 without it), ``slot_rate`` at
    gamma 0.4 to 1.1 on the protocol's start states (the most slots a side that fill within its
    1000 steps with no episode torn: 2 / 3 / 4 / 5 / 6 / 7 from gamma 0.4 / 0.5 / 0.55 / 0.7 / 0.8 / 1;
    floor(7 gamma) stays at or below them, with a slot to spare between those gammas).
    ``gammas``: the range of the observed gamma where it docks (below it two slots do not fill in an
    episode, above it the convoy passes more); without the filter, and outside the range, it is the convoy.

    >>> import numpy as np
    >>> obs = np.zeros((1, 1, 53), np.float32); obs[..., 2] = 1.0; obs[..., 48] = 1.0   # gamma 1, filtered
    >>> obs[..., 50:52] = [-3.0, 0.2]                       # 3 m before the opening, 0.2 m off the axis
    >>> DockPolicy()(obs)[0, 0].round(3).tolist()            # along +x and to the lane at y = 0.6
    [1.0, 0.4]
    """

    #: the observation blocks it reads: evaluate() and render turn them on for it
    observe_control = True
    observe_situation = True
    #: the task whose geometry it is built for (evaluate() refuses another)
    task_name = "gap"

    def __init__(
        self,
        residual: bool = False,
        gammas: tuple[float, float] = (0.4, 3.5),
        lane: float = 0.6,
        corridor: float = 2.17,
        row_x: float = 2.6,
        row_y: float = 0.7,
        row_dy: float = 1.4,
        slots: int = 7,
        slot_rate: float | None = 7.0,
        docked_x: float = 2.4,
        bridge: tuple[float, float] = (1.15, 0.45),
        behind: float = 0.3,
        gain: float = 3.0,
        slow: float = 0.3,
        slow_x: float = -1.0,
        slow_y: float = 0.75,
        give_way: float | None = 0.5,
        alongside: tuple[float, float] = (-0.5, 1.0),
    ) -> None:
        if not isinstance(residual, bool):
            raise TypeError(f"residual must be a bool, got {residual!r}")
        if isinstance(gammas, (str, bytes)) or not hasattr(gammas, "__len__") or len(gammas) != 2:
            raise ValueError(f"gammas must be a range (low, high) with 0 < low <= high, got {gammas!r}")
        lo, hi = (float(g) for g in gammas)
        if not (0 < lo <= hi):
            raise ValueError(f"gammas must be a range (low, high) with 0 < low <= high, got {gammas!r}")
        if isinstance(slots, bool) or not isinstance(slots, int) or slots < 1:
            raise ValueError(f"slots must be an int >= 1, got {slots!r}")
        if slot_rate is not None and not (_is_real(slot_rate) and math.isfinite(slot_rate) and slot_rate > 0):
            raise ValueError(f"slot_rate must be a finite number > 0 (slots a side per unit of gamma) or None, got {slot_rate!r}")
        if give_way is not None and not (_is_real(give_way) and math.isfinite(give_way) and give_way >= 0):
            raise ValueError(f"give_way must be a finite distance >= 0 (m) or None, got {give_way!r}")
        pair = tuple(alongside) if isinstance(alongside, (tuple, list)) else ()
        if len(pair) != 2 or not all(_is_real(a) and math.isfinite(a) for a in pair) or not pair[0] <= pair[1]:
            raise ValueError(f"alongside must be a range (behind, ahead) of dx in m with behind <= ahead, got {alongside!r}")
        lo_dx, hi_dx = float(pair[0]), float(pair[1])
        if not corridor < docked_x <= row_x:
            raise ValueError(f"need corridor < docked_x <= row_x, got {corridor}, {docked_x}, {row_x}")
        self.residual, self.gammas = residual, (lo, hi)
        self.lane, self.corridor, self.row_x, self.row_y, self.row_dy = lane, corridor, row_x, row_y, row_dy
        self.slot_rate = None if slot_rate is None else float(slot_rate)
        self.slots, self.docked_x, self.bridge, self.behind, self.gain = slots, docked_x, tuple(bridge), behind, gain
        self.slow, self.slow_x, self.slow_y = slow, slow_x, slow_y
        self.give_way = None if give_way is None else float(give_way)
        self.alongside = (lo_dx, hi_dx)
        self._convoy = ConvoyPolicy()

    #: the controllers it acts as, by :meth:`mode`: docking, or the convoy (outside ``gammas``)
    MODES = ("dock", "convoy")

    def mode(self, obs: NDArray[np.float32]) -> NDArray[np.intp]:
        """Each robot's mode at ``obs``, an index into :attr:`MODES` (obs.shape[:-1])."""
        return np.where(self._docking(obs), 0, 1)

    def _docking(self, obs: NDArray[np.float32]) -> NDArray[np.bool_]:
        """Which robots dock: behind the filter, with the observed gamma in ``gammas`` (obs.shape[:-1])."""
        gamma, filtered = _observed_control(obs)
        return filtered & (gamma >= self.gammas[0]) & (gamma <= self.gammas[1])  # type: ignore[no-any-return]

    def row_slots(self, obs: NDArray[np.float32]) -> Array:
        """How many slots a side the row of each robot of ``obs`` has at its observed gamma (obs.shape[:-1])."""
        gamma, _ = _observed_control(obs)
        full = np.full(obs.shape[:-1], float(self.slots))
        if self.slot_rate is None:
            return full
        # the observed gamma is log10 in float32: 1e-4 keeps a gamma of k / slot_rate at k slots, not k - 1
        return np.clip(np.floor(self.slot_rate * gamma + 1e-4), 1.0, full)  # type: ignore[no-any-return]

    def dock_actions(self, obs: NDArray[np.float32]) -> Array:
        """The docking rule's actions for every robot of ``obs`` (..., 4 + 5 K + 9)."""
        k = _neighbour_width(obs.shape[-1])
        o = np.asarray(obs, dtype=np.float64)
        pos = o[..., -3:-1]
        x, y = pos[..., 0], pos[..., 1]
        side = np.where(y >= 0, 1.0, -1.0)
        nb = o[..., 4 : 4 + 5 * k].reshape(*o.shape[:-1], k, 5)  # dx, dy, dvx, dvy, mask
        nbx, nby = x[..., None] + nb[..., 0], y[..., None] + nb[..., 1]
        nb_side = np.where(nby >= 0, 1.0, -1.0)  # the sides as a robot's own (y = 0 is the upper one)
        docked = (nb[..., 4] > 0.5) & (nbx >= self.docked_x) & (nb_side == side[..., None])
        lowest = np.where(docked, np.abs(nby), np.inf).min(axis=-1)
        farthest = self.row_y + self.row_dy * (self.row_slots(obs) - 1)
        want = np.where(np.isfinite(lowest), lowest - self.row_dy, farthest)  # |y| of the slot to take
        full = want < self.row_y - 0.3
        ay = np.abs(y)
        push = np.where((x > self.slow_x) & (ay > self.slow_y), self.slow, 1.0)
        if self.give_way is not None:  # wait while a robot nearer the lane is alongside
            lane_y = side * self.lane
            nearer = np.abs(nby - lane_y[..., None]) < np.abs(y - lane_y)[..., None] - self.give_way
            beside = (nb[..., 0] >= self.alongside[0]) & (nb[..., 0] <= self.alongside[1])
            ahead = (nb[..., 4] > 0.5) & (nb_side == side[..., None]) & nearer & beside
            push = np.where(ahead.any(axis=-1), 0.0, push)
        queue = np.clip(np.stack([push, side * self.lane - y], -1), -1.0, 1.0)
        committed = x >= self.docked_x  # moving into the row: the slot at its own height
        at_height = np.abs(ay - want) < 0.15
        own_slot = self.row_y + self.row_dy * np.round((ay - self.row_y) / self.row_dy)
        slot_y = np.where(committed, own_slot, want)
        across = ~committed & ~at_height & (x < self.corridor - 0.1)  # first across to the corridor, then up it
        tx = np.where(committed | at_height, self.row_x, self.corridor)
        ty = side * np.where(across, np.maximum(ay, self.row_y), slot_y)
        target = np.stack([tx, ty], -1)
        bridge = np.stack([np.full_like(x, self.bridge[0]), side * self.bridge[1]], -1)
        target = np.where((full & ~committed)[..., None], bridge, target)
        behind = np.clip(self.gain * (target - pos), -1.0, 1.0)
        return np.where((x > self.behind)[..., None], behind, queue)  # type: ignore[no-any-return]

    def __call__(self, obs: Any) -> Array:
        o = np.asarray(obs, dtype=np.float32)  # (..., obs_dim): (swarms, robots, obs_dim) or an SB3 VecEnv's (slots, obs_dim)
        docking = self._docking(o)
        out = np.asarray(self._convoy(o), dtype=np.float64)
        if docking.any():
            out[docking] = self.dock_actions(o[docking])
        return out

    def params(self) -> dict[str, Any]:
        """Its geometry and gamma range: ``DockPolicy(**params())`` acts the same (a run records them)."""
        keys = ("gammas", "lane", "corridor", "row_x", "row_y", "row_dy", "slots", "slot_rate", "docked_x", "bridge", "behind",
                "gain", "slow", "slow_x", "slow_y", "give_way", "alongside")  # fmt: skip
        return {k: list(v) if isinstance(v, tuple) else v for k, v in ((k, getattr(self, k)) for k in keys)}

    def __repr__(self) -> str:
        return f"DockPolicy(residual={self.residual}, gammas={self.gammas}, slot_rate={self.slot_rate}, give_way={self.give_way})"
