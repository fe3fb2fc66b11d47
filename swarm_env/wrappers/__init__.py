"""Wrappers around the swarm envs, installed as ``swarm_env.wrappers``."""

from swarm_env.wrappers.cbf_filter import CBFSafetyFilter
from swarm_env.wrappers.frequency import FrequencyResponseEvaluator, GymFrequencyResponse, ParallelFrequencyResponse

__all__ = ["CBFSafetyFilter", "FrequencyResponseEvaluator", "GymFrequencyResponse", "ParallelFrequencyResponse"]
