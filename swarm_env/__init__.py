"""swarm-env: the robotic swarm of "Frequency response of swarm deformation with control barrier function".

The package exposes one batched simulation core (:class:`SwarmCore`) and its front ends:
a PettingZoo parallel env (:func:`parallel_env`), with the paper's base model as every robot's
reference action (:class:`BaseModelPolicy`).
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
