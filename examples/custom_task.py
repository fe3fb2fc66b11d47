"""A task of your own in one class: herd the swarm into a circle around a point, behind the CBF filter.

A task (:class:`swarm_env.tasks.Task`) says what the swarm is asked to do: the configuration it runs
in (field, obstacles), the start state, each robot's observation, the reward, termination and extra
info. Every front end takes it as ``task=``: the PettingZoo env here, and equally
``gymnasium.make("SwarmCBF-v0", task=...)`` and ``swarm_env.rl.RobotSlotVecEnv(task=...)``.

    python examples/custom_task.py [--gamma 5] [--steps 1500]
"""

from __future__ import annotations

import argparse

import numpy as np

import swarm_env
from swarm_env.tasks import StepContext, Task
from swarm_env.wrappers import CBFSafetyFilter


class HerdTask(Task):
    """Gather every robot within ``radius`` of ``goal``; the episode ends when they all are.

    ## Observation
    The built-in local observation (see ``help(swarm_env.tasks.FieldTask)``) with the field
    direction replaced by the unit vector towards the goal (a source field centred on it).

    ## Reward
    | term     | value                                            |
    |----------|--------------------------------------------------|
    | distance | -(distance to the goal beyond ``radius``) / 10 m |
    | arrival  | +1 on the step the whole swarm is inside         |

    ## Info
    ``outside``: how many robots are still farther than ``radius`` from the goal.
    """

    name = "herd"

    def __init__(self, goal: tuple[float, float] = (8.0, 0.0), radius: float = 5.0) -> None:
        self.goal = goal
        self.radius = radius

    def configure(self, config: swarm_env.SwarmConfig) -> swarm_env.SwarmConfig:
        return config.replace(field="source", source=self.goal)  # the field direction points at the goal

    def _beyond(self, core) -> np.ndarray:
        return np.maximum(np.linalg.norm(core.positions - np.asarray(self.goal), axis=-1) - self.radius, 0.0)

    def reward(self, ctx: StepContext) -> np.ndarray:
        beyond = self._beyond(ctx.core)
        arrived = (beyond.max(axis=1) == 0.0)[:, None]
        return -beyond / 10.0 + arrived

    def terminated(self, ctx: StepContext) -> np.ndarray:
        return self._beyond(ctx.core).max(axis=1) == 0.0

    def info(self, ctx: StepContext) -> dict[str, np.ndarray]:
        return {"outside": (self._beyond(ctx.core) > 0).sum(axis=1)}


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--gamma", type=float, default=5.0, help="CBF parameter (default 5)")
    p.add_argument("--steps", type=int, default=1500, help="episode length in control periods (default 1500 = 30 s)")
    args = p.parse_args(argv)
    env = CBFSafetyFilter(swarm_env.parallel_env(task=HerdTask(), max_episode_steps=args.steps), gamma=args.gamma)
    policy = swarm_env.BaseModelPolicy()  # the paper's controller climbs the goal's field
    obs, infos = env.reset(seed=0)
    ret, worst, steps, ended = 0.0, np.inf, 0, False
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(policy(obs, infos))
        ret += float(np.mean(list(rewards.values())))
        worst = min(worst, infos["robot_0"]["min_distance"])
        steps += 1
        ended = terms["robot_0"]
    outside = infos["robot_0"]["outside"]
    print(
        f"{'arrived' if ended else 'time up'} after {steps} steps: return {ret:.2f}, {outside} robots outside, "
        f"min distance {worst:.4f} m (r_s = {env.unwrapped.config.r_s} m)"
    )
    return {"return": ret, "steps": steps, "arrived": float(ended), "min_distance": worst, "outside": outside}


if __name__ == "__main__":
    main()
