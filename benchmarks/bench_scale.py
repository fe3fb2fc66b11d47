"""Cost per robot-step against swarm size (one swarm), with and without the CBF, and peak memory.

    python benchmarks/bench_scale.py                 # 1k, 3k, 10k, 100k robots
    python benchmarks/bench_scale.py --quick         # tiny sizes (smoke test)
    python benchmarks/bench_scale.py --json out.json

Each size runs in its own subprocess, so its peak resident memory (``ru_maxrss``) is its own. One
step is the pipeline's single step path (``SwarmPipeline.advance``: base model, the filter when there
is one, exact zero-order hold) on a hexagonal swarm; "+ obs" adds the observations and rewards of
``step`` (the RL path). Reports microseconds per robot-step (the mean over the steps of the run: the
occasional step that rebuilds a Verlet neighbour list is counted, amortized) and the ratio of each
size's cost to the smallest size's.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np


def _measure(n: int, mode: str, seconds: float) -> dict[str, float]:
    from swarm_env import SwarmConfig, SwarmPipeline
    from swarm_env.tasks import PeriodicTask

    cfg = SwarmConfig.paper_case(1, n_robots=n, layout="hexagonal")
    gamma = None if mode == "base" else 5.0
    condition = "sampled" if mode == "cbf sampled" else "paper"
    pipe = SwarmPipeline(cfg, PeriodicTask(), batch_size=1, gamma=gamma, condition=condition, residual=True)
    pipe.reset(seed=0)
    zeros = np.zeros((1, n, 2))
    run = pipe.step if mode == "base + obs" else pipe.advance
    run(zeros)  # warm-up: numba compile/cache load, first tree
    times = []
    start = time.perf_counter()
    while time.perf_counter() - start < seconds or len(times) < 3:
        t0 = time.perf_counter()
        run(zeros)
        times.append(time.perf_counter() - t0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    return {"us_per_robot_step": float(np.mean(times)) / n * 1e6, "steps": len(times), "peak_rss_bytes": rss}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement")
    parser.add_argument("--json", default=None, help="write the results here")
    parser.add_argument("--child", nargs=3, metavar=("N", "MODE", "SECONDS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        n, mode, secs = int(args.child[0]), args.child[1], float(args.child[2])
        print(json.dumps(_measure(n, mode, secs)))
        return {}
    sizes = (300, 1000) if args.quick else (1_000, 3_000, 10_000, 100_000)
    seconds = 0.2 if args.quick else args.seconds
    modes = ("base", "base + obs", "cbf paper", "cbf sampled")
    out: dict = {"load_average_before": os.getloadavg()[0], "rows": []}
    print(f"{'robots':>8} {'mode':<12} {'us/robot-step':>14} {'x smallest':>11} {'peak RSS':>10}")
    first: dict[str, float] = {}
    for n in sizes:
        for mode in modes:
            r = subprocess.run(
                [sys.executable, __file__, "--child", str(n), mode, str(seconds)], capture_output=True, text=True, check=True
            )
            res = json.loads(r.stdout.strip().splitlines()[-1])
            first.setdefault(mode, res["us_per_robot_step"])
            res.update(robots=n, mode=mode, ratio_to_smallest=res["us_per_robot_step"] / first[mode])
            out["rows"].append(res)
            print(
                f"{n:>8} {mode:<12} {res['us_per_robot_step']:>14.2f} {res['ratio_to_smallest']:>11.2f} "
                f"{res['peak_rss_bytes'] / 2**20:>8.0f} MB",
                flush=True,
            )
    out["load_average_after"] = os.getloadavg()[0]
    print(f"load average: {out['load_average_before']:.2f} before, {out['load_average_after']:.2f} after")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
