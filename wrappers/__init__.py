"""Wrappers around the swarm envs, installed as ``swarm_env.wrappers``."""

from swarm_env.wrappers.cbf_filter import CBFSafetyFilter

__all__ = ["CBFSafetyFilter"]
