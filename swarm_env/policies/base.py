"""Hand-written policies: the paper's base model, uniform random actions, and full action along the field.

Two shapes of policy live in the package:

* a **per-agent policy** for the PettingZoo env: ``policy(observations, infos) -> {agent: action}``
  (:class:`BaseModelPolicy`);
* a **batched policy** for the pipeline, the sweep and the evaluation: ``policy(obs) -> actions``
  with ``obs`` (swarms, robots, obs_dim) float32 and actions (swarms, robots, 2) in the envs'
  action convention (force = action_scale * action; one policy shared by all robots, as in RL
  training). Trained policies (:mod:`swarm_env.policies.sb3`) and :class:`RandomPolicy` are batched.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["BaseModelPolicy", "FieldPolicy", "RandomPolicy"]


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


class RandomPolicy:
    """Uniform random actions in [-1, 1] per component, from its own seeded generator (batched).

    ``seed`` is anything :func:`numpy.random.default_rng` takes; :meth:`reset` restarts the stream,
    so every rollout that resets it draws the same actions.

    >>> import numpy as np
    >>> policy = RandomPolicy(seed=0)
    >>> policy(np.zeros((3, 4, 47), np.float32)).shape
    (3, 4, 2)
    """

    def __init__(self, seed: Any = None) -> None:
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Restart the generator from ``seed``."""
        self.rng = np.random.default_rng(self.seed)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        b, n = np.shape(obs)[:2]
        return self.rng.uniform(-1.0, 1.0, size=(b, n, 2))

    def __repr__(self) -> str:
        return f"RandomPolicy(seed={self.seed!r})"


class FieldPolicy:
    """One action unit along the observed field direction (observation entries 2, 3), batched: a
    hand-written baseline beside the learned policies. ``residual=True`` adds it to the base model
    (``"field+base"`` in the evaluation).

    >>> import numpy as np
    >>> obs = np.zeros((1, 2, 47), np.float32); obs[..., 2] = 1.0
    >>> FieldPolicy()(obs)[0, 0].tolist()
    [1.0, 0.0]
    """

    def __init__(self, residual: bool = False) -> None:
        self.residual = bool(residual)

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        return np.asarray(obs[..., 2:4], dtype=np.float64)

    def __repr__(self) -> str:
        return f"FieldPolicy(residual={self.residual})"
