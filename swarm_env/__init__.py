"""swarm-env: the robotic swarm of "Frequency response of swarm deformation with control barrier function".

One batched simulation core (:class:`SwarmCore`, state (batch, robots, 2)) and one control pipeline
on it (:class:`~swarm_env.pipeline.SwarmPipeline`: action map, CBF safety filter, step, task) serve
every front end:

* :func:`parallel_env` / :func:`env`: PettingZoo parallel / AEC env, one agent per robot, the
  paper's base model as every robot's reference action (:class:`BaseModelPolicy`);
* ``gymnasium.make("SwarmCBF-v0")`` (registered on import) and its batched vector env;
* :class:`ControlSpec`: gamma, condition, backend, action scale, residual mode, intervention
  penalty, filter options, taken by every front end under the same keywords;
* :mod:`swarm_env.tasks`: tasks as scenarios (``"periodic"``, ``"source"``, ``"gap"``, your own);
* :mod:`swarm_env.cbf`: the decentralized CBF safety filter (QP 15) as a pure batched function,
  and :mod:`swarm_env.safe_set`, the set its guarantee starts from;
* :mod:`swarm_env.wrappers`: ``CBFSafetyFilter`` (any policy made safe) and
  ``FrequencyResponseEvaluator`` (rho_Tf, eq. 20);
* :mod:`swarm_env.policies` and :mod:`swarm_env.rollout`: policies, the one controller model, the
  one rollout loop;
* :mod:`swarm_env.evaluation`: the paper's frequency sweep (``frequency_sweep``), its results, the
  RL evaluation and the safety runs;
* :mod:`swarm_env.analysis`: the linearised deformation mode and a recommended gamma range.

Importing the package loads none of numba, pandas, cvxpy, matplotlib or torch: each is imported
where it is first used (numba kernels compile, or load from numba's cache, on their first call).
"""

from swarm_env import wrappers  # light; makes swarm_env.wrappers.CBFSafetyFilter work after `import swarm_env`
from swarm_env.config import LAYOUTS, SwarmConfig
from swarm_env.control import DEFAULT_ACTION_SCALE, ControlSpec
from swarm_env.core import SwarmCore
from swarm_env.fields import AttractantField, NoField, PeriodicField, SourceField
from swarm_env.obstacles import Circle, Obstacle, Segment, box_walls
from swarm_env.parallel import SwarmParallelEnv, env, parallel_env
from swarm_env.pipeline import SwarmPipeline
from swarm_env.policies.base import BaseModelPolicy, RandomPolicy
from swarm_env.registration import register_envs
from swarm_env.tasks import FieldTask, PeriodicTask, RewardWeights, SourceTask, Task, make_task

__version__ = "0.1.0"

register_envs()  # Gymnasium 1.x has no plugin loader: register SwarmCBF-v0 on import
__all__ = [
    "DEFAULT_ACTION_SCALE",
    "LAYOUTS",
    "AttractantField",
    "BaseModelPolicy",
    "Circle",
    "ControlSpec",
    "FieldTask",
    "NoField",
    "Obstacle",
    "PeriodicField",
    "PeriodicTask",
    "RandomPolicy",
    "RewardWeights",
    "Segment",
    "SourceField",
    "SourceTask",
    "SwarmConfig",
    "SwarmCore",
    "SwarmParallelEnv",
    "SwarmPipeline",
    "Task",
    "__version__",
    "box_walls",
    "env",
    "make_task",
    "parallel_env",
    "register_envs",
    "wrappers",
]
