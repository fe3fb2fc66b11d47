"""swarm-env: the robotic swarm of "Frequency response of swarm deformation with control barrier function".

One batched simulation core (:class:`SwarmCore`, state (batch, robots, 2)) serves every front end:

* :func:`parallel_env`: PettingZoo parallel env, one agent per robot, the paper's base model as every
  robot's reference action (:class:`BaseModelPolicy`);
* ``gymnasium.make("SwarmCBF-v0")`` (registered on import) and its batched vector env;
* :mod:`swarm_env.cbf`: the decentralized CBF safety filter (QP 15) as a pure batched function;
* :mod:`swarm_env.wrappers`: ``CBFSafetyFilter`` (any policy made safe) and
  ``FrequencyResponseEvaluator`` (rho_Tf, eq. 20);
* :mod:`swarm_env.evaluation`: the paper's frequency sweep (``frequency_sweep``) and its results;
* :mod:`swarm_env.analysis`: the linearised deformation mode and a recommended gamma range.
"""

from swarm_env.config import LAYOUTS, RewardWeights, SwarmConfig
from swarm_env.core import SwarmCore
from swarm_env.fields import AttractantField, NoField, PeriodicField, SourceField
from swarm_env.obstacles import Circle, Obstacle, Segment, box_walls
from swarm_env.parallel import SwarmParallelEnv, parallel_env
from swarm_env.policies import BaseModelPolicy
from swarm_env.registration import register_envs

__version__ = "0.1.0"

register_envs()  # Gymnasium 1.x has no plugin loader: register SwarmCBF-v0 on import
__all__ = [
    "LAYOUTS",
    "AttractantField",
    "BaseModelPolicy",
    "Circle",
    "NoField",
    "Obstacle",
    "PeriodicField",
    "RewardWeights",
    "Segment",
    "SourceField",
    "SwarmConfig",
    "SwarmCore",
    "SwarmParallelEnv",
    "__version__",
    "box_walls",
    "parallel_env",
    "register_envs",
]
