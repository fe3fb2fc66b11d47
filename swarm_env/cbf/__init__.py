"""Decentralized control-barrier-function safety filter (section 3.2 of the paper)."""

from swarm_env.cbf.constraints import CBFRows, cbf_rows
from swarm_env.cbf.filter import BACKENDS, CBFReport, SafetyFilter
from swarm_env.cbf.qp import HAVE_NUMBA, STATUS, solve_batch

__all__ = ["BACKENDS", "HAVE_NUMBA", "STATUS", "CBFReport", "CBFRows", "SafetyFilter", "cbf_rows", "solve_batch"]
