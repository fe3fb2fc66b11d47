"""PettingZoo wrapper: every robot's action goes through the CBF safety filter."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import EzPickle
from pettingzoo.utils.wrappers import BaseParallelWrapper

from swarm_env.control import DEFAULT_CONDITION, FILTER_OPTIONS
from swarm_env.parallel import SwarmParallelEnv

__all__ = ["CBFSafetyFilter"]


class CBFSafetyFilter(BaseParallelWrapper, EzPickle):
    """Make any policy safe: filter every robot's action through the decentralized CBF QP (15).

    A configuring wrapper, not an intercepting one: it installs a :class:`swarm_env.cbf.SafetyFilter`
    in the wrapped env's control pipeline (``env.unwrapped.pipeline.apply_control``) and then passes
    ``reset``/``step`` through. The env's one step path maps each action to its nominal input u_nom,i
    and replaces it with u_safe,i = argmin 1/2 ||u - u_nom,i||^2 subject to the CBF constraints,
    obstacle rows and the actuator box, before it reaches the dynamics. The filter belongs to the
    env from then on (``wrapped.env`` is filtered too); ``swarm_env.parallel_env(gamma=5.0)`` builds
    the same filtered env in one call, with the same trajectories.

    Infos: ``infos[agent]["cbf"]`` is that robot's filter report (``u_nominal`` and ``u_safe`` in
    newtons, ``n_active``, ``n_constraints``, ``min_h``, ``feasible``, ``fallback``, ``unsafe`` (outside the
    safe set: :mod:`swarm_env.safe_set`), ``status``,
    ``intervention`` = ||u_safe - u_nom|| / action_scale), and ``infos[agent]["reference_action"]``
    (like ``env.reference_actions()``) is the paper's input behind the filter, u_hat = f_P + f_F
    (eq. 14), in action units: the obstacle term f_O is replaced by the CBF constraints, as in the paper.

    Args:
        env: a :class:`swarm_env.SwarmParallelEnv` (possibly wrapped) without a filter yet.
        gamma: CBF parameter (> 0). backend: "exact" (default) or "cvxpy".
        condition: ``"sampled"`` (default: the sampled-data CBF, exact under the zero-order hold and
            always feasible, see :mod:`swarm_env.cbf.constraints`) or ``"paper"`` (eq. 12 as written).
        intervention_penalty: if > 0, subtract ``intervention_penalty * ||u_safe - u_nom|| / action_scale``
            from each robot's reward (off by default).
        **filter_kwargs: passed to :class:`~swarm_env.cbf.SafetyFilter` (actuator_box,
            obstacle_distance, relaxation_weight, use_numba, on_solver_failure); unknown names raise ``TypeError``.

    Example:
        >>> import numpy as np
        >>> import swarm_env
        >>> from swarm_env.wrappers import CBFSafetyFilter
        >>> env = CBFSafetyFilter(swarm_env.parallel_env(), gamma=5.0)
        >>> obs, infos = env.reset(seed=0)
        >>> actions = {a: 6 * env.action_space(a).sample() for a in env.agents}  # a reckless policy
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
        condition: str = DEFAULT_CONDITION,
        **filter_kwargs: Any,
    ) -> None:
        if not isinstance(getattr(env, "unwrapped", None), SwarmParallelEnv):
            raise TypeError(f"CBFSafetyFilter wraps a swarm_env parallel env, got {type(env).__name__}")
        unknown = set(filter_kwargs) - FILTER_OPTIONS
        if unknown:
            from swarm_env.config import unknown_option_error

            raise unknown_option_error(
                "CBFSafetyFilter",
                sorted(unknown)[0],
                sorted(FILTER_OPTIONS | {"gamma", "backend", "intervention_penalty", "condition"}),
            )
        pipeline = env.unwrapped.pipeline
        if pipeline.safety_filter is not None:
            raise ValueError("this env already has a safety filter (CBFSafetyFilter applied twice, or parallel_env(gamma=...)?)")
        if gamma is None:
            raise TypeError("gamma must be a number > 0 (to run without the filter, do not wrap the env)")
        if np.ndim(gamma) != 0:
            raise TypeError(f"gamma must be one number > 0 for the env's swarm, got {gamma!r}")
        control = pipeline.control.replace(
            gamma=gamma,
            backend=backend,
            condition=condition,
            intervention_penalty=intervention_penalty,
            filter_options=filter_kwargs,
        )
        super().__init__(env)
        EzPickle.__init__(
            self, env, gamma, backend, intervention_penalty, condition, **filter_kwargs
        )  # after: the base chain resets it
        pipeline.apply_control(control)

    @property
    def safety_filter(self):
        """The installed :class:`~swarm_env.cbf.SafetyFilter`."""
        return self.env.unwrapped.pipeline.safety_filter
