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

Kernels with many parameters take them as small tuples in the layouts of named tuples
(:class:`~swarm_env.kernels.cbf.CBFParams`, ``CBFState``, ...): the entry points build the named
tuple and pass ``tuple(it)``, since numba types a plain tuple argument in C but a named one in Python
(microseconds per call, which shows at small batches). A kernel names the scalar tuples again
(``CBFParams(*params)``; numba's parallel lowering accepts a captured named tuple built by its class)
and takes the arrays out by index before its parallel loop: numba loses writes through a tuple
captured by a ``prange`` loop (numba issues 5872 and 7135), and through names unpacked from a tuple
(``a, b = t``) in some loop shapes, so inside the loop arrays travel as plain names. The core's
small, frequent kernels keep scalar arguments.
"""

from swarm_env.kernels.jit import HAVE_NUMBA, PARALLEL_MIN_ROBOTS

__all__ = ["HAVE_NUMBA", "PARALLEL_MIN_ROBOTS"]
