"""Policies and controllers, below every front end, the training and the evaluation.

* :class:`BaseModelPolicy` (the paper's controller for the PettingZoo env), :class:`RandomPolicy`,
  :class:`FieldPolicy`, :class:`ConvoyPolicy` and :class:`DockPolicy` (it reads the situation entries);
* :class:`SB3Policy`, :class:`RunPolicy`, :func:`load_policy`: trained stable-baselines3 policies
  (``rl`` extra), as batched callables;
* :class:`Controller`: the one controller model of the sweep and the evaluation (a policy and the
  filter it runs behind), with :func:`resolve_controllers` and :func:`paper_controllers`.

The rollout loop that runs them on the pipeline is :func:`swarm_env.rollout.rollout`.
"""

from swarm_env.policies.base import BaseModelPolicy, ConvoyPolicy, FieldPolicy, RandomPolicy
from swarm_env.policies.controllers import PAPER_GAMMAS, Controller, load_policies, paper_controllers, resolve_controllers
from swarm_env.policies.dock import DockPolicy
from swarm_env.policies.sb3 import RunPolicy, SB3Policy, is_model_path, load_policy, task_from_spec

__all__ = [
    "PAPER_GAMMAS",
    "BaseModelPolicy",
    "Controller",
    "ConvoyPolicy",
    "DockPolicy",
    "FieldPolicy",
    "RandomPolicy",
    "RunPolicy",
    "SB3Policy",
    "is_model_path",
    "load_policies",
    "load_policy",
    "paper_controllers",
    "resolve_controllers",
    "task_from_spec",
]
