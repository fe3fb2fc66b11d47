"""Throughput of the batched core and of the PettingZoo env (robot-steps per second).

    python benchmarks/bench_core.py            # batch 1, 64, 4096 swarms of 20 robots + parallel_env
    python benchmarks/bench_core.py --quick    # tiny budget (smoke test)

One core step = base model (eqs. 2-5) for every robot + exact zero-order-hold integration,
no CBF. The PettingZoo figure includes observations, rewards, infos and dict packing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import swarm_env
from swarm_env import BaseModelPolicy, SwarmConfig, SwarmCore
from swarm_env.base_model import base_forces


def bench_core(batch: int, seconds: float) -> float:
    core = SwarmCore(SwarmConfig.paper_case(1), batch_size=batch)
    core.reset(np.random.default_rng(0))
    core.step(base_forces(core).total)  # warm-up
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        core.step(base_forces(core).total)
        steps += 1
    return steps * batch * core.n_robots / (time.perf_counter() - start)


def bench_parallel_env(seconds: float) -> float:
    env = swarm_env.parallel_env(SwarmConfig.paper_case(1), max_steps=10**9)
    policy = BaseModelPolicy()
    obs, infos = env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        obs, _, _, _, infos = env.step(policy(obs, infos))
        steps += 1
    return steps * env.num_agents / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="tiny budget, for smoke tests")
    parser.add_argument("--seconds", type=float, default=3.0, help="wall time per measurement")
    args = parser.parse_args(argv)
    seconds = 0.05 if args.quick else args.seconds
    batches = (1, 8) if args.quick else (1, 64, 4096)
    results = {}
    print(f"{'front end':<28}{'robot-steps/s':>16}")
    for b in batches:
        results[f"core batch={b}"] = bench_core(b, seconds)
    results["parallel_env (20 robots)"] = bench_parallel_env(seconds)
    for name, value in results.items():
        print(f"{name:<28}{value:>16,.0f}")
    return results


if __name__ == "__main__":
    main()
