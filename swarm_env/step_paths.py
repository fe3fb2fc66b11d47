"""What the pipeline's two step paths return, and the one-kernel path's entry to its kernel.

:class:`~swarm_env.pipeline.SwarmPipeline` turns one step's actions into the input the core
integrates in one of two ways, chosen in ``set_filter``: the separate path (the action map, then each
safety filter on its swarms; every configuration) or the one-kernel path (the paper's condition
alone on small obstacle-free swarms, with numba: the paper's sweep), which forms the base model's
pair term, the action map and the filter's QPs in one pass of :mod:`swarm_env.kernels.paper`
(:class:`PaperStep`) with the separate path's bits. Both return a :class:`StepInputs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.cbf.filter import CBFReport
from swarm_env.cbf.fused import cbf_params, paper_build
from swarm_env.core import COLLISION_TOL, PairSummary
from swarm_env.kernels.cbf import CBFState, ObstacleRows, QPOut
from swarm_env.kernels.pairs import pair_params
from swarm_env.kernels.paper import StepIO

__all__ = ["PaperStep", "StepInputs"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class StepInputs:
    """What a step path gives for one step.

    Attributes:
        u: the input handed to the core (its actuator box clips it), (batch, robots, 2).
        u_nominal: the input after the action map, before the filter.
        report: the filter's :class:`~swarm_env.cbf.CBFReport` of the filtered swarms, or None.
        pairs: the start state's pair summary if this step computed or used it (the base model's
            pair term for residual swarms, the one-kernel step), else None.
    """

    u: Array
    u_nominal: Array
    report: Any
    pairs: PairSummary | None


class PaperStep:
    """The one-kernel step of one configuration and filter: its constants computed once (in ``set_filter``).

    Raises ``ValueError`` for a configuration with obstacles (their rows and f_O come from numpy).
    """

    def __init__(self, config: Any, *, box: bool, rho: float, box_shortcut: bool = True) -> None:
        if config.obstacles:
            raise ValueError("the one-kernel step is obstacle-free (obstacle rows and f_O come from numpy)")
        # as the kernel takes them (plain tuples: see swarm_env.kernels)
        self.params = tuple(cbf_params(config, box=box, rho=rho, condition="paper", box_shortcut=box_shortcut))
        self.pair = tuple(pair_params(float(config.k_F), float(config.r_c), float(config.r_v), float(config.r_s - COLLISION_TOL)))

    def __call__(self, pos, vel, actions, scale, residual, on, slot, gamma, f_P) -> StepInputs:
        """One step's pair terms, nominal inputs and paper-condition QPs in one kernel pass.

        (The pipeline has checked the arguments' shapes and types; numba does not check bounds.)
        ``actions`` (batch, robots, 2) in action units, ``scale`` newtons per unit, ``residual`` and
        ``on`` (batch,) flags (a correction to the base model; behind the filter), ``slot`` (batch,)
        each swarm's rank among the swarms ``on``, ``gamma`` (batch,) (read where ``on``), ``f_P`` the
        base model's field term. The inputs, report and start-state pair summary have the bits of the
        separate path (:meth:`SwarmCore.pair_summary`, the pipeline's action map, the fused filter);
        u = u_nom on the swarms not ``on``. Raises ``ValueError`` if the state or a nominal input is
        not finite.
        """
        bsz, n, _ = pos.shape
        n_on = int(np.count_nonzero(on))
        u_nom = np.empty((bsz, n, 2))
        out = QPOut.empty(n_on, n)
        f_F, min_d, coll = np.empty((bsz, n, 2)), np.empty(bsz), np.empty(bsz, dtype=np.int64)
        u_all, u_nom_on = np.empty((bsz, n, 2)), np.empty((n_on, n, 2))
        step = tuple(StepIO(True, on, actions, float(scale), residual, f_P, slot, f_F, min_d, coll, u_all, u_nom_on))
        state = tuple(CBFState(pos, vel, u_nom, gamma))
        bad = paper_build(bsz * n)(state, self.params, self.pair, tuple(ObstacleRows.none(bsz, n)), tuple(out), step)
        if bad == 2:
            raise ValueError("positions and velocities must be finite")
        if bad:
            raise ValueError("u_nominal must be finite (got NaN or inf: actions x action_scale, or the base model's input)")
        report = CBFReport.of_exact(u_nom_on, out.u, out.status, out.n_active, out.n_cons, out.min_h, out.unsafe)
        return StepInputs(u_all, u_nom, report, PairSummary(f_F, min_d, coll))
