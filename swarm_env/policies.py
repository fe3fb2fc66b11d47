"""Reference policies."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["BaseModelPolicy"]


class BaseModelPolicy:
    """The paper's base model (eq. 2) as a policy for the parallel env.

    Maps ``(observations, infos)`` to ``{agent: infos[agent]["reference_action"]}``, the base model's
    input (in action units) at the state the observations were taken in. The actions stay float64,
    so the env reproduces the paper's controller exactly (a float32 cast would round the forces).

    >>> import swarm_env
    >>> env = swarm_env.parallel_env(n_robots=4)
    >>> policy = swarm_env.BaseModelPolicy()
    >>> obs, infos = env.reset(seed=1)
    >>> obs, rew, term, trunc, infos = env.step(policy(obs, infos))
    """

    def __call__(self, observations: dict[str, Any], infos: dict[str, dict[str, Any]]) -> dict[str, NDArray[np.float64]]:
        missing = [a for a in observations if "reference_action" not in infos.get(a, {})]
        if missing:
            raise KeyError(f"infos lack 'reference_action' for agents {missing[:5]}: pass the infos the env returned")
        return {a: np.asarray(infos[a]["reference_action"], dtype=np.float64) for a in observations}
