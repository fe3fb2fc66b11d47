"""Throughput of the batched core and of the PettingZoo env (robot-steps per second).

    python benchmarks/bench_core.py            # batch 1, 64, 4096 swarms of 20 robots + parallel_env
                                               # (20 robots; 1 000 robots bare and behind CBFSafetyFilter)
    python benchmarks/bench_core.py --quick    # tiny budget (smoke test)

One core step = base model (eqs. 2-5) for every robot + exact zero-order-hold integration,
no CBF. The PettingZoo figures include observations, rewards, infos and dict packing; for the
1 000-agent env the time per step is split into the policy (BaseModelPolicy on the dicts), the
control pipeline (physics, filter, observations, rewards, infos as arrays), the action dict's
unpacking and the rest of ``step`` (the per-agent dicts).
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
    env = swarm_env.parallel_env(SwarmConfig.paper_case(1), max_episode_steps=10**9)
    policy = BaseModelPolicy()
    obs, infos = env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        obs, _, _, _, infos = env.step(policy(obs, infos))
        steps += 1
    return steps * env.num_agents / (time.perf_counter() - start)


class _Timed:
    """Wraps a callable and adds its wall time to ``total``."""

    def __init__(self, fn):
        self.fn, self.total = fn, 0.0

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - t0


def bench_parallel_env_large(seconds: float, n: int, gamma: float | None) -> dict[str, float]:
    """Env steps/s of the PettingZoo env with ``n`` agents (hexagonal layout), and ms per step by part."""
    from swarm_env.wrappers import CBFSafetyFilter

    base = swarm_env.parallel_env(SwarmConfig.paper_case(1, n_robots=n, layout="hexagonal"), max_episode_steps=10**9)
    env = base if gamma is None else CBFSafetyFilter(base, gamma=gamma)
    policy = _Timed(BaseModelPolicy())
    obs, infos = env.reset(seed=0)
    env.step(policy(obs, infos))  # warm-up (numba kernels)
    pipe = base.unwrapped.pipeline
    pipe.step = _Timed(pipe.step)  # instance attributes: the env calls these two by attribute lookup
    base.actions_to_array = _Timed(base.actions_to_array)
    policy.total = 0.0
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        obs, _, _, _, infos = env.step(policy(obs, infos))
        steps += 1
    wall = time.perf_counter() - start
    ms = 1e3 / steps
    parts = {"policy": policy.total, "pipeline": pipe.step.total, "action dict": base.actions_to_array.total}
    out = {"env steps/s": steps / wall}
    out.update({f"ms/step {k}": v * ms for k, v in parts.items()})
    out["ms/step rest of step (dicts)"] = (wall - sum(parts.values())) * ms
    return out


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
    n = 100 if args.quick else 1000
    for gamma in (None, 5.0):
        label = f"parallel_env ({n} robots{'' if gamma is None else f', CBFSafetyFilter gamma={gamma:g}'})"
        large = bench_parallel_env_large(seconds, n, gamma)
        print(f"{label}: " + ", ".join(f"{k} {v:,.2f}" for k, v in large.items()))
        results.update({f"{label} {k}": v for k, v in large.items()})
    return results


if __name__ == "__main__":
    main()
