"""Every numba kernel of the package, below every other module (they import numpy and each other only).

* :mod:`~swarm_env.kernels.jit`: how they are compiled (numba imported on first use, parallel and
  serial builds, :data:`~swarm_env.kernels.jit.HAVE_NUMBA`).
* :mod:`~swarm_env.kernels.pairs`: the base model's pair term, eq. (4), and the dense and sparse
  loops over robot pairs (f_F, minimum distance, collisions).
* :mod:`~swarm_env.kernels.state`: the swarms' extents, the zero-order-hold step, the periodic
  field's direction.
* :mod:`~swarm_env.kernels.qp`: the scalar solver of one robot's QP.
* :mod:`~swarm_env.kernels.cbf`: the fused CBF kernels' parameters, rows and per-robot solve;
  :mod:`~swarm_env.kernels.robots` and :mod:`~swarm_env.kernels.paper` loop over robots and over
  swarms with them.

The Python entry points that allocate the outputs, pick a build and call a kernel live with their
callers: :mod:`swarm_env._accel` (the core's kernels), :mod:`swarm_env.cbf.qp` and
:mod:`swarm_env.cbf.fused` (the filter's), :mod:`swarm_env.step_paths` (the pipeline's one-kernel
step). Each has a numpy counterpart for ``SWARM_ENV_DISABLE_NUMBA=1`` or an install without numba.

Kernels take their parameters as small named tuples where they have many, and take the arrays out by
attribute before their parallel loop: numba loses writes through a tuple captured by a ``prange`` loop
(numba issues 5872 and 7135), and also through names unpacked from a tuple (``a, b = t``) in some
loop shapes, so inside the loop arrays travel as plain names taken with ``t.a``. A named tuple captured
by the loop must be a kernel argument or built there by its class (numba's parallel lowering looks
for its definition). The core's small, frequent kernels keep scalar arguments: a tuple argument costs
about a microsecond more per call from Python.
"""

from swarm_env.kernels.jit import HAVE_NUMBA, PARALLEL_MIN_ROBOTS

__all__ = ["HAVE_NUMBA", "PARALLEL_MIN_ROBOTS"]
