"""Wrappers around the swarm envs, installed as ``swarm_env.wrappers``."""

__all__: list[str] = []
