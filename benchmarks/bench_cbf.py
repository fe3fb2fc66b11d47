"""Throughput of the CBF safety filter backends (time per robot-QP, microseconds).

    python benchmarks/bench_cbf.py            # 20, 1000, 100000 robots (batch 1, 50, 5000 swarms of 20)
    python benchmarks/bench_cbf.py --quick    # tiny sizes and budget (smoke test)

States are realistic: SwarmCore(SwarmConfig.paper_case(1), batch) reset with a seed and stepped
--steps control periods with the base model (eq. 2). The nominal input is the raw base-model
force (eq. 14) times --scale (default 5), so that most robots' CBF rows bind; the table reports the
fraction of robots whose QP is not unconstrained (status != 0) and the fraction relaxed (status 2).

Backends, all through SafetyFilter (gamma = --gamma, actuator box on):

* exact/numba  use_numba=True; the first call (JIT compile, or load from numba's on-disk cache)
  is timed apart and excluded. A cold compile is also timed in a fresh subprocess with an
  empty NUMBA_CACHE_DIR (skipped with --quick or --no-cold-jit).
* exact/numpy  use_numba=False, after one untimed warm-up call.
* cvxpy        cvxpy + Clarabel, one QP per robot. It is slow per QP, so it is timed on a
  random subsample of whole swarms (at most --cvxpy-qps robot-QPs; one swarm re-solved for
  batch 1) after one untimed pass that builds the cvxpy problems, and the per-QP time is
  extrapolated to the full size.

"filter" is the whole SafetyFilter.filter call per robot; "build" is cbf_rows (constraint
building) and "solve" is qp.solve_batch alone (for cvxpy: CvxpyQPSolver.solve alone; its filter
call also runs cbf_rows and the exact solver, which it falls back to on solver failure).
Times are the best (least) of repeated calls within the --seconds budget, as timeit reports.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from swarm_env import SwarmConfig, SwarmCore
from swarm_env.base_model import base_forces
from swarm_env.cbf import SafetyFilter, cbf_rows, qp

_COLD_JIT_SCRIPT = r"""
import time, numpy as np
from swarm_env.cbf import qp
A = np.zeros((2, 3, 2)); A[:, 0] = (1.0, 0.0); A[:, 1] = (-1.0, 0.0); A[:, 2] = (0.0, 1.0)
b = np.array([[-1.0, 5.0, 5.0], [1.0, 5.0, 5.0]]); valid = np.ones((2, 3), bool); soft = valid.copy()
u_hat = np.array([[0.0, 10.0], [0.0, 0.0]])
t = time.perf_counter(); qp.solve_batch(A, b, valid, soft, u_hat, 200.0, 1e4, True); first = time.perf_counter() - t
t = time.perf_counter(); qp.solve_batch(A, b, valid, soft, u_hat, 200.0, 1e4, True); second = time.perf_counter() - t
print(first - second)
"""


def busy_cpu_seconds() -> float:
    """Busy CPU seconds of the whole machine since boot (Linux /proc/stat; 0.0 elsewhere)."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return 0.0
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def own_cpu_seconds() -> float:
    """CPU seconds of this process and its waited-for children (the cold-JIT subprocess)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def make_state(batch: int, steps: int, scale: float, seed: int):
    """Positions, velocities and nominal inputs (batch, 20, 2) of a stepped paper-case-1 swarm batch."""
    config = SwarmConfig.paper_case(1)
    core = SwarmCore(config, batch_size=batch)
    core.reset(np.random.default_rng(seed))
    for _ in range(steps):
        core.step(base_forces(core).total)
    return config, core.positions.copy(), core.velocities.copy(), scale * base_forces(core).raw


def best_time(fn, seconds: float, min_repeats: int) -> tuple[float, int]:
    """Least wall time of fn() over repeats until `seconds` have passed (at least min_repeats).

    The minimum (as timeit reports) rather than the median: it is the cost of the code itself,
    robust to other processes competing for the CPUs, which hits numba's parallel loop hardest.
    """
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < min_repeats or time.perf_counter() - start < seconds:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.min(times)), len(times)


def cold_jit_compile_seconds() -> float | None:
    """JIT compile time of the numba kernel, measured in a subprocess with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache_dir:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
        env.pop("SWARM_ENV_DISABLE_NUMBA", None)
        proc = subprocess.run([sys.executable, "-c", _COLD_JIT_SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        print(f"(cold JIT measurement failed: {proc.stderr.strip().splitlines()[-1:]})")
        return None
    return float(proc.stdout.strip().splitlines()[-1])


def bench_exact(config, pos, vel, u_nom, gamma, use_numba, seconds, min_repeats, condition="paper") -> dict[str, float]:
    """Filter total, cbf_rows and solve_batch times (seconds per call) of the exact backend."""
    flt = SafetyFilter(config, gamma=gamma, backend="exact", use_numba=use_numba, condition=condition)
    bsz, n, _ = pos.shape
    g = np.full(bsz, float(gamma))
    t = time.perf_counter()
    u, report = flt.filter(pos, vel, u_nom)  # warm-up (JIT compile / cache load for numba)
    first = time.perf_counter() - t
    kw = {"obstacle_distance": flt.obstacle_distance, "include_box": flt.actuator_box, "condition": condition, "u_nominal": u_nom}
    rows = cbf_rows(config, pos, vel, g, **kw)
    M, R = rows.b.shape[-1], bsz * n
    args = (rows.A.reshape(R, M, 2), rows.b.reshape(R, M), rows.valid.reshape(R, M), rows.soft.reshape(R, M))
    u_hat = u_nom.reshape(R, 2)
    umax, rho = flt._umax, flt.relaxation_weight
    total, reps = best_time(lambda: flt.filter(pos, vel, u_nom), seconds, min_repeats)
    build, _ = best_time(lambda: cbf_rows(config, pos, vel, g, **kw), seconds, min_repeats)
    solve, _ = best_time(lambda: qp.solve_batch(*args, u_hat, umax, rho, use_numba), seconds, min_repeats)
    return {
        "first": first,
        "total": total,
        "build": build,
        "solve": solve,
        "repeats": reps,
        "M": M,
        "u": u,
        "status": report.status,
    }


def bench_cvxpy(config, pos, vel, u_nom, gamma, max_qps, seconds, seed) -> dict[str, float]:
    """cvxpy filter total and solve-only time per robot-QP, on a subsample of whole swarms."""
    bsz, n, _ = pos.shape
    n_swarms = max(1, min(bsz, max_qps // n))
    idx = np.sort(np.random.default_rng(seed + 1).choice(bsz, size=n_swarms, replace=False))
    passes = max(1, max_qps // (n_swarms * n))  # batch 1: re-solve the one swarm to reach ~max_qps QPs
    p, v, un = pos[idx], vel[idx], u_nom[idx]
    flt = SafetyFilter(config, gamma=gamma, backend="cvxpy", condition="paper")
    u, report = flt.filter(p, v, un)  # untimed: builds the cvxpy problems (one per row count)
    g = np.full(n_swarms, float(gamma))
    rows = cbf_rows(config, p, v, g, obstacle_distance=flt.obstacle_distance, include_box=flt.actuator_box)
    M, R = rows.b.shape[-1], n_swarms * n
    args = (rows.A.reshape(R, M, 2), rows.b.reshape(R, M), rows.valid.reshape(R, M), rows.soft.reshape(R, M))
    u_hat = un.reshape(R, 2)

    def run_filter():
        for _ in range(passes):
            flt.filter(p, v, un)

    def run_solve():
        for _ in range(passes):
            flt._cvxpy.solve(*args, u_hat)

    total, _ = best_time(run_filter, seconds, 1)
    solve, _ = best_time(run_solve, seconds, 1)
    qps = passes * R
    return {
        "total": total / qps,
        "solve": solve / qps,
        "qps": qps,
        "idx": idx,
        "u": u,
        "failed": int((report.solver_status != "optimal").sum()),
    }


def bench_conditions(batches, args, seconds: float, min_repeats: int) -> dict[str, float]:
    """The exact backend (numba) under the "sampled" and the "paper" condition, same states, one run.

    Two nominal inputs: the over-driven base model of the main table, and a random corner of the
    actuator box for every robot (what an adversarial or untrained policy asks for).
    """
    out: dict[str, float] = {}
    print("\ncondition cost: exact/numba filter, us per robot-QP (mean rows per robot in brackets)")
    print(f"{'robots':>8}  {'nominal input':<22}{'paper':>16}{'sampled':>16}{'sampled/paper':>15}")
    for batch in batches:
        config, pos, vel, u_base = make_state(batch, args.steps, args.scale, args.seed)
        rng = np.random.default_rng(args.seed)
        inputs = {f"{args.scale:g} x base model": u_base, "random box corner": 200.0 * rng.choice([-1.0, 1.0], pos.shape)}
        n = batch * config.n_robots
        for label, u_nom in inputs.items():
            t, m = {}, {}
            for cond in ("paper", "sampled"):
                r = bench_exact(config, pos, vel, u_nom, args.gamma, True, seconds, min_repeats, condition=cond)
                flt = SafetyFilter(config, gamma=args.gamma, condition=cond)
                m[cond] = float(flt.filter(pos, vel, u_nom)[1].n_constraints.mean())
                t[cond] = r["total"] * 1e6 / n
            ratio = t["sampled"] / t["paper"]
            out[f"n={n} {label} sampled/paper"] = ratio
            paper = f"{t['paper']:>9.3f} [{m['paper']:4.1f}]"
            sampled = f"{t['sampled']:>9.3f} [{m['sampled']:4.1f}]"
            print(f"{n:>8,}  {label:<22}{paper}{sampled}{ratio:>15.2f}")
    return out


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="tiny sizes and budget, for smoke tests")
    parser.add_argument("--seconds", type=float, default=1.0, help="wall-time budget per measurement")
    parser.add_argument("--steps", type=int, default=50, help="base-model steps before measuring")
    parser.add_argument("--scale", type=float, default=5.0, help="nominal input = scale * base_forces().raw")
    parser.add_argument("--gamma", type=float, default=5.0, help="CBF parameter gamma")
    parser.add_argument("--cvxpy-qps", type=int, default=300, help="max robot-QPs solved by cvxpy per size")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's, all cores)")
    parser.add_argument("--no-cold-jit", action="store_true", help="skip the cold numba compile (subprocess)")
    args = parser.parse_args(argv)
    seconds = 0.02 if args.quick else args.seconds
    min_repeats = 1 if args.quick else 3
    batches = (1, 5) if args.quick else (1, 50, 5000)
    cvxpy_qps = 20 if args.quick else args.cvxpy_qps
    if not qp.HAVE_NUMBA:
        raise SystemExit("numba is not available (or SWARM_ENV_DISABLE_NUMBA is set): pip install 'swarm-env[fast]'")
    import numba

    if args.threads is not None:
        numba.set_num_threads(args.threads)
    busy0, own0 = busy_cpu_seconds(), own_cpu_seconds()
    wall = time.perf_counter()
    results: dict[str, float] = {}
    rows_out = []
    for batch in batches:
        config, pos, vel, u_nom = make_state(batch, args.steps, args.scale, args.seed)
        n = batch * config.n_robots
        nb = bench_exact(config, pos, vel, u_nom, args.gamma, True, seconds, min_repeats)
        if batch == batches[0]:
            from swarm_env.cbf import fused

            stats = fused._kernels()["paper_swarms"][1].stats  # batch 1 x 20 robots: the serial per-swarm kernel
            results["numba first call s"] = nb["first"]
            results["numba first call cache hit"] = float(sum(stats.cache_hits.values()) > 0)
        npy = bench_exact(config, pos, vel, u_nom, args.gamma, False, seconds, min_repeats)
        cp = bench_cvxpy(config, pos, vel, u_nom, args.gamma, cvxpy_qps, seconds, args.seed)
        status = nb["status"]
        active = float(np.mean(status != 0))
        relaxed = float(np.mean(status == 2))
        du_numpy = float(np.max(np.abs(npy["u"] - nb["u"])))
        du_cvxpy = float(np.max(np.abs(cp["u"] - nb["u"][cp["idx"]])))
        us = 1e6 / n
        row = {
            "robots": n,
            "batch": batch,
            "M": nb["M"],
            "active": active,
            "relaxed": relaxed,
            "numba": (nb["total"] * us, nb["build"] * us, nb["solve"] * us),
            "numpy": (npy["total"] * us, npy["build"] * us, npy["solve"] * us),
            "cvxpy": (cp["total"] * 1e6, cp["solve"] * 1e6),
            "cvxpy_qps": cp["qps"],
            "cvxpy_failed": cp["failed"],
            "du_numpy": du_numpy,
            "du_cvxpy": du_cvxpy,
        }
        rows_out.append(row)
        key = f"n={n}"
        results[f"{key} status!=0 fraction"] = active
        results[f"{key} relaxed fraction"] = relaxed
        for name in ("numba", "numpy"):
            total, build, solve = row[name]
            results[f"{key} exact-{name} filter us/QP"] = total
            results[f"{key} exact-{name} build us/QP"] = build
            results[f"{key} exact-{name} solve us/QP"] = solve
        results[f"{key} cvxpy filter us/QP"] = row["cvxpy"][0]
        results[f"{key} cvxpy solve us/QP"] = row["cvxpy"][1]
        results[f"{key} cvxpy QPs measured"] = float(cp["qps"])
        results[f"{key} cvxpy/numba filter"] = row["cvxpy"][0] / row["numba"][0]
        results[f"{key} cvxpy/numba solve"] = row["cvxpy"][1] / row["numba"][2]
        results[f"{key} cvxpy/numpy filter"] = row["cvxpy"][0] / row["numpy"][0]
        results[f"{key} cvxpy/numpy solve"] = row["cvxpy"][1] / row["numpy"][2]
    conditions = bench_conditions(batches, args, seconds, min_repeats)
    results.update(conditions)
    cold = None if (args.quick or args.no_cold_jit) else cold_jit_compile_seconds()
    if cold is not None:
        results["numba cold compile s"] = cold
    results["wall s"] = time.perf_counter() - wall

    print(
        f"CBF filter, paper case 1, gamma={args.gamma:g}, u_nom = {args.scale:g} x base_forces().raw "
        f"after {args.steps} base-model steps, seed {args.seed}; numba threads: {numba.get_num_threads()}"
    )
    cpus = os.cpu_count() or 1
    busy1 = busy_cpu_seconds()
    others = (busy1 - busy0 - (own_cpu_seconds() - own0)) / results["wall s"] if busy0 and busy1 else math.nan
    results["other processes' CPU (cores)"] = others
    print(f"CPUs: {cpus}; CPU used by other processes during the run: {others:.2f} cores (from /proc/stat)")
    if others > 0.2:
        print("WARNING: other processes competed for the CPUs; timings (numba parallel, small batches) are inflated")
    print("time per robot-QP in microseconds (best of repeated calls); filter = build + solve + overhead\n")
    head = f"{'robots':>8}{'batch':>7}{'M':>4}{'st!=0':>7}{'relax':>7}"
    print(f"{head}  {'backend':<13}{'filter':>10}{'build':>10}{'solve':>10}  note")
    for r in rows_out:
        head = f"{r['robots']:>8,}{r['batch']:>7}{r['M']:>4}{r['active']:>7.1%}{r['relaxed']:>7.2%}"
        blank = " " * len(head)
        t, b, s = r["numba"]
        print(f"{head}  {'exact/numba':<13}{t:>10.3f}{b:>10.3f}{s:>10.3f}")
        t, b, s = r["numpy"]
        print(f"{blank}  {'exact/numpy':<13}{t:>10.3f}{b:>10.3f}{s:>10.3f}  max|u-u_numba| = {r['du_numpy']:.1e}")
        t, s = r["cvxpy"]
        fail = f", {r['cvxpy_failed']} non-optimal" if r["cvxpy_failed"] else ""
        print(
            f"{blank}  {'cvxpy':<13}{t:>10.1f}{'':>10}{s:>10.1f}  extrapolated from {r['cvxpy_qps']} QPs "
            f"(~{t * r['robots'] / 1e6:.3g} s per full filter call); max|u-u_numba| = {r['du_cvxpy']:.1e}{fail}"
        )
    print("\nratio cvxpy / exact per robot-QP")
    print(f"{'robots':>8}{'vs numba filter':>17}{'vs numba solve':>16}{'vs numpy filter':>17}{'vs numpy solve':>16}")
    for r in rows_out:
        cf, cs = r["cvxpy"]
        print(
            f"{r['robots']:>8,}{cf / r['numba'][0]:>17,.0f}{cs / r['numba'][2]:>16,.0f}"
            f"{cf / r['numpy'][0]:>17,.0f}{cs / r['numpy'][2]:>16,.0f}"
        )
    hit = "cache load, on-disk numba cache hit" if results["numba first call cache hit"] else "JIT compile, cache miss"
    print(f"\nnumba first call (excluded above): {results['numba first call s']:.2f} s ({hit})")
    if cold is not None:
        print(f"numba cold JIT compile (fresh subprocess, empty NUMBA_CACHE_DIR): {cold:.2f} s")
    elif not args.quick:
        print("numba cold JIT compile: not measured")
    print(f"benchmark wall time: {results['wall s']:.1f} s")
    return results


if __name__ == "__main__":
    main()
