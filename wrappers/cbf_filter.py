"""PettingZoo wrapper: every robot's action goes through the CBF safety filter."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from swarm_env.cbf import CBFReport, SafetyFilter
from swarm_env.parallel import SwarmParallelEnv

__all__ = ["CBFSafetyFilter"]


class CBFSafetyFilter(BaseParallelWrapper):
    """Make any policy safe: filter every robot's action through the decentralized CBF QP (15).

    The actions a policy sends are the nominal inputs u_nom,i; the wrapper replaces them with
    u_safe,i = argmin 1/2 ||u - u_nom,i||^2 subject to the CBF constraints (12) (and obstacle rows and
    the actuator box), see :class:`swarm_env.cbf.SafetyFilter`, before they reach the dynamics.

    Infos: ``infos[agent]["cbf"]`` is that robot's filter report (nominal and safe input, number of
    active constraints, min h, feasible, fallback, status) and ``infos[agent]["reference_action"]`` is
    replaced by the paper's raw input u_hat = f_P + f_F (eq. 14): behind the filter, the obstacle term
    f_O is replaced by the CBF constraints, as in the paper.

    Args:
        env: a :class:`swarm_env.SwarmParallelEnv` (possibly wrapped).
        gamma: CBF parameter (> 0). backend: "exact" (default) or "cvxpy".
        intervention_penalty: if > 0, subtract ``intervention_penalty * ||u_safe - u_nom||`` from each
            robot's reward (off by default).
        **filter_kwargs: passed to :class:`~swarm_env.cbf.SafetyFilter` (actuator_box,
            obstacle_distance, relaxation_weight); unknown names raise ``TypeError``.

    Example:
        >>> import numpy as np
        >>> import swarm_env
        >>> from swarm_env.wrappers import CBFSafetyFilter
        >>> env = CBFSafetyFilter(swarm_env.parallel_env(), gamma=5.0)
        >>> obs, infos = env.reset(seed=0)
        >>> actions = {a: env.action_space(a).sample() for a in env.agents}  # a reckless policy
        >>> obs, rewards, terms, truncs, infos = env.step(actions)
        >>> infos["robot_0"]["cbf"]["feasible"]
        True
    """

    def __init__(
        self,
        env: Any,
        gamma: float = 5.0,
        backend: str = "exact",
        intervention_penalty: float = 0.0,
        **filter_kwargs: Any,
    ) -> None:
        if not isinstance(getattr(env, "unwrapped", None), SwarmParallelEnv):
            raise TypeError(f"CBFSafetyFilter wraps a swarm_env parallel env, got {type(env).__name__}")
        allowed = {"actuator_box", "obstacle_distance", "relaxation_weight", "use_numba"}
        unknown = set(filter_kwargs) - allowed
        if unknown:
            from swarm_env.config import unknown_option_error

            raise unknown_option_error(
                "CBFSafetyFilter", sorted(unknown)[0], sorted(allowed | {"gamma", "backend", "intervention_penalty"})
            )
        if not (np.isfinite(intervention_penalty) and intervention_penalty >= 0):
            raise ValueError(f"intervention_penalty must be >= 0, got {intervention_penalty!r}")
        super().__init__(env)
        self.safety_filter = SafetyFilter(env.unwrapped.config, gamma=gamma, backend=backend, **filter_kwargs)
        self.intervention_penalty = float(intervention_penalty)
        self.last_report: CBFReport | None = None

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, self._reference_infos(infos)

    def step(self, actions: dict[str, Any]):
        base = self.env.unwrapped
        u_nom = base.actions_to_array(actions)[None]
        core = base.core
        u_safe, report = self.safety_filter.filter(core.positions, core.velocities, u_nom)
        self.last_report = report
        agents = list(base.agents)
        safe_actions = {a: u_safe[0, i] for i, a in enumerate(base.possible_agents) if a in actions}
        obs, rewards, terms, truncs, infos = self.env.step(safe_actions)
        infos = self._reference_infos(infos)
        for i, a in enumerate(base.possible_agents):
            if a in infos:
                infos[a]["cbf"] = report.robot(0, i)
        if self.intervention_penalty:
            dev = np.linalg.norm(report.u_safe[0] - report.u_nominal[0], axis=-1)
            for i, a in enumerate(base.possible_agents):
                if a in rewards and a in agents:
                    rewards[a] -= self.intervention_penalty * float(dev[i])
        return obs, rewards, terms, truncs, infos

    def _reference_infos(self, infos: dict[str, dict]) -> dict[str, dict]:
        raw = self.env.unwrapped.core.base_forces().reference(filtered=True)[0]
        for i, a in enumerate(self.env.unwrapped.possible_agents):
            if a in infos:
                infos[a]["reference_action"] = raw[i].copy()
        return infos
