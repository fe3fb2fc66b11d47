"""Per-swarm episode statistics, shared by the SB3 VecEnv (training logs) and the RL evaluation."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EPISODE_KEYS", "EpisodeStats"]

#: What an episode summary holds.
EPISODE_KEYS = ("return", "length", "success", "fragmented", "collisions", "min_distance", "interventions")


class EpisodeStats:
    """Accumulates, per swarm of a batch, what one episode did.

    * ``return``: sum over steps of the mean reward over robots;
    * ``length``: steps; ``success`` and ``fragmented``: the task's values at the last step
      (NaN / False if the task reports none);
    * ``collisions``: robot-pair-steps closer than r_s; ``min_distance``: the smallest inter-robot
      distance of the episode;
    * ``interventions``: the fraction of robot-steps whose input the safety filter changed
      (||u_safe - u_nominal|| > 1e-9 action units).
    """

    def __init__(self, batch_size: int) -> None:
        self.batch_size = batch_size
        self._ret = np.zeros(batch_size)
        self._len = np.zeros(batch_size, dtype=np.int64)
        self._coll = np.zeros(batch_size, dtype=np.int64)
        self._mind = np.full(batch_size, np.inf)
        self._inter = np.zeros(batch_size)
        self._success = np.full(batch_size, np.nan)
        self._frag = np.zeros(batch_size, dtype=bool)

    def reset(self, mask: NDArray[np.bool_] | None = None, min_distance: NDArray[np.float64] | None = None) -> None:
        """Start new episodes for the swarms in ``mask`` (all by default), at distances ``min_distance``."""
        m = np.ones(self.batch_size, dtype=bool) if mask is None else mask
        self._ret[m] = 0.0
        self._len[m] = 0
        self._coll[m] = 0
        self._mind[m] = np.inf if min_distance is None else min_distance[m]
        self._inter[m] = 0.0
        self._success[m] = np.nan
        self._frag[m] = False

    def update(self, rewards: NDArray[np.float64], infos: Any, active: NDArray[np.bool_] | None = None) -> None:
        """Add one step (``rewards`` (batch, robots), the pipeline's ``BatchInfo``) for the ``active`` swarms."""
        a = np.ones(self.batch_size, dtype=bool) if active is None else active
        sw = infos.swarm
        self._ret[a] += rewards.mean(axis=1)[a]
        self._len[a] += 1
        self._coll[a] += sw["collisions"][a]
        self._mind[a] = np.minimum(self._mind[a], sw["min_distance"][a])
        if "cbf" in infos.robot:
            changed = infos.robot["cbf"]["intervention"] > 1e-9
            self._inter[a] += changed.mean(axis=1)[a]
        if "success" in sw:
            self._success[a] = sw["success"][a]
        if "fragmented" in sw:
            self._frag[a] = sw["fragmented"][a]

    def summary(self, b: int) -> dict[str, float]:
        """Swarm b's episode so far."""
        n = max(int(self._len[b]), 1)
        return {
            "return": float(self._ret[b]),
            "length": int(self._len[b]),
            "success": float(self._success[b]),
            "fragmented": bool(self._frag[b]),
            "collisions": int(self._coll[b]),
            "min_distance": float(self._mind[b]),
            "interventions": float(self._inter[b] / n),
        }
