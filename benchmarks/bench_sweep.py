"""Speed of the paper's full frequency sweep (3 cases x {no CBF + 7 gammas} x 15 omegas x 20 trials).

    python benchmarks/bench_sweep.py           # measures each case's throughput on a slice, extrapolates
    python benchmarks/bench_sweep.py --full    # runs the whole sweep (writes to a temporary folder)
    python benchmarks/bench_sweep.py --full --workers 1   # the same on one process (default: the usable cores)
    python benchmarks/bench_sweep.py --quick   # smoke test

The extrapolation is for one process; ``--full`` runs the sweep as ``swarm-env sweep`` does, on
``--workers`` processes. The slice is every controller x 20 trials at one frequency (160 swarms; the sweep itself batches up
to 1024 swarms, so the extrapolation is conservative), through the production path (`simulate`). The extrapolation
multiplies by the exact number of swarm-steps the full plan needs (runs last max(3 T_f, 30 s)).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import tempfile
import time

import numpy as np

from swarm_env import SwarmConfig
from swarm_env.evaluation import DEFAULT_OMEGAS, frequency_sweep, paper_controllers
from swarm_env.evaluation.sweep import initial_positions, simulate
from swarm_env.metrics import run_duration


def plan_swarm_steps(n_controllers: int, omegas, trials: int, T_c: float = 0.02) -> int:
    return sum(int(math.ceil(run_duration(2 * math.pi / w) / T_c - 1e-9)) for w in omegas) * n_controllers * trials


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny slice, for smoke tests")
    p.add_argument("--full", action="store_true", help="run the complete sweep instead of extrapolating")
    p.add_argument("--steps", type=int, default=300, help="steps simulated per slice (default 300)")
    p.add_argument("--workers", type=int, default=None, help="processes for --full (default: the usable cores)")
    args = p.parse_args(argv)
    ctrls = list(paper_controllers().values())
    trials = 2 if args.quick else 20
    steps = 20 if args.quick else args.steps
    out: dict[str, float] = {}
    if args.full:
        from swarm_env.evaluation import WorkerPool

        workers = args.workers if args.workers is not None else len(os.sched_getaffinity(0))
        if workers < 1:
            p.error(f"--workers must be >= 1 (worker processes), got {workers}")
        start = time.perf_counter()
        # one pool for the three cases; --workers 1 runs in this process, as swarm-env sweep --workers 1 does
        with tempfile.TemporaryDirectory() as tmp, WorkerPool(workers) if workers > 1 else contextlib.nullcontext() as pool:
            for case in (1, 2, 3):
                t0 = time.perf_counter()
                frequency_sweep(case=case, trials=trials, out=f"{tmp}/case{case}", progress=True, executor=pool)
                out[f"case{case}_s"] = time.perf_counter() - t0
        out["full_sweep_s"] = time.perf_counter() - start
        cases = ", ".join(f"case {c} {out[f'case{c}_s']:.0f} s" for c in (1, 2, 3))
        print(f"full sweep on {workers} worker process(es): {out['full_sweep_s']:.0f} s ({cases})")
        return out
    total_s = 0.0
    cfg1 = SwarmConfig.paper_case(1)  # warm-up: numba kernels load/compile outside the timed slices
    simulate(cfg1, ctrls, np.full(len(ctrls), 2 * math.pi), np.stack([initial_positions(cfg1, 0, 0)] * len(ctrls)), 3)
    print(f"{'case':<6}{'batch':>7}{'swarm-steps/s':>16}{'robot-steps/s':>16}{'plan swarm-steps':>18}{'extrapolated s':>16}")
    for case in (1, 2, 3):
        cfg = SwarmConfig.paper_case(case)
        runs = [(c, tr) for c in ctrls for tr in range(trials)]
        pos0 = np.stack([initial_positions(cfg, 0, tr) for _, tr in runs])
        t0 = time.perf_counter()
        simulate(cfg, [c for c, _ in runs], np.full(len(runs), 2 * math.pi), pos0, steps)
        rate = len(runs) * steps / (time.perf_counter() - t0)
        need = plan_swarm_steps(len(ctrls), DEFAULT_OMEGAS, 20)
        total_s += need / rate
        out[f"case{case}_swarm_steps_per_s"] = rate
        print(f"{case:<6}{len(runs):>7}{rate:>16,.0f}{rate * cfg.n_robots:>16,.0f}{need:>18,}{need / rate:>16,.0f}")
    out["extrapolated_full_sweep_s"] = total_s
    print(f"extrapolated full paper sweep (3 cases x 8 controllers x 15 omegas x 20 trials): {total_s:,.0f} s")
    return out


if __name__ == "__main__":
    main()
