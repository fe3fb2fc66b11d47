"""Gymnasium registration of the swarm envs.

Gymnasium 1.x has no plugin loader: call :func:`register_envs` (idempotent) before
``gymnasium.make("SwarmCBF-v0")`` or ``gymnasium.make_vec("SwarmCBF-v0", num_envs=...)``.
The entry points are strings, so registering imports nothing heavy.

>>> import gymnasium
>>> from swarm_env.registration import register_envs
>>> register_envs()
>>> gymnasium.spec("SwarmCBF-v0").max_episode_steps
1500
"""

from __future__ import annotations

import gymnasium

__all__ = ["ENV_IDS", "register_envs"]

ENV_IDS = ("SwarmCBF-v0",)


def register_envs() -> None:
    """Register ``SwarmCBF-v0`` (:class:`swarm_env.gym_env.SwarmCBFEnv`, vector entry point
    :class:`swarm_env.gym_env.SwarmCBFVectorEnv`, 1500 steps = 30 s); a second call does nothing."""
    if "SwarmCBF-v0" in gymnasium.registry:
        return
    gymnasium.register(
        id="SwarmCBF-v0",
        entry_point="swarm_env.gym_env:SwarmCBFEnv",
        vector_entry_point="swarm_env.gym_env:SwarmCBFVectorEnv",
        max_episode_steps=1500,
    )
