"""swarm-env beside its peers, in one process: VMAS (batched multi-agent simulator), TorchRL envs and DAQP (QP solver).

    python benchmarks/bench_peers.py            # both peers, if installed
    python benchmarks/bench_peers.py --quick    # tiny budget (smoke test)
    python benchmarks/bench_peers.py --json out.json

Neither peer is a dependency: ``pip install vmas daqp`` (VMAS needs torch; use the repository's
constraints file so that pip takes the CPU build: ``pip install -c constraints.txt vmas daqp``).
A peer that is not installed is skipped with a message.

* **VMAS** (CPU, torch): a scenario of 20 disc agents of radius r_s / 2 with random continuous
  actions (VMAS's own physics: drag, collision forces between every pair of agents, Euler
  integration), against the swarm-env core on 20 robots (base model + exact zero-order hold), in
  robot-steps per second per batch size. The two do different physics; the ratio says what a
  batched step of a 20-disc swarm costs in each, not which is more accurate.
* **TorchRL** (needs the ``torchrl`` extra): env-only swarm-steps per second at 64 swarms of 20 robots
  of ``swarm_env.torchrl.SwarmEnv.step`` against the pipeline's own ``step`` under it (what the
  TorchRL adapter costs), with and without the filter, and against VMAS's TorchRL env (``VmasEnv``)
  on the 20-disc scenario above.
* **DAQP**: the decentralised CBF QPs (15) of random Case 1 states (paper condition, gamma = 5,
  actuator box as bounds), solved one by one with DAQP and in one batch with the package's exact
  solver. Reports microseconds per robot-QP (DAQP: its own C solve time and the wall time of the
  Python call; ours: wall time of the batch) and the largest difference of the solutions.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from swarm_env import SwarmConfig, SwarmCore
from swarm_env.base_model import base_forces


def bench_swarm_env(batch: int, seconds: float) -> float:
    core = SwarmCore(SwarmConfig.paper_case(1), batch_size=batch)
    core.reset(np.random.default_rng(0))
    core.step(base_forces(core).total)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        core.step(base_forces(core).total)
        steps += 1
    return steps * batch * 20 / (time.perf_counter() - start)


def _vmas_swarm() -> object | None:
    """VMAS's scenario of 20 disc agents of radius r_s / 2 on a grid, nothing else (None: VMAS not installed)."""
    try:
        import torch
        from vmas.simulator.core import Agent, Sphere, World
        from vmas.simulator.scenario import BaseScenario
    except ImportError:
        return None

    class Swarm(BaseScenario):
        def make_world(self, batch_dim, device, **kwargs):
            world = World(batch_dim, device, dt=0.02, drag=0.25)
            for i in range(20):
                world.add_agent(Agent(name=f"a{i}", shape=Sphere(radius=0.4), u_multiplier=1.0))
            return world

        def reset_world_at(self, env_index=None):
            for i, agent in enumerate(self.world.agents):
                pos = torch.tensor([float(i % 5), float(i // 5)], device=self.world.device)
                agent.set_pos(pos.expand(self.world.batch_dim, 2).clone(), batch_index=env_index)

        def observation(self, agent):
            return agent.state.pos

        def reward(self, agent):
            return torch.zeros(self.world.batch_dim, device=self.world.device)

    return Swarm()


def bench_vmas(batch: int, seconds: float) -> float | None:
    scenario = _vmas_swarm()
    if scenario is None:
        return None
    import torch
    from vmas import make_env

    torch.set_num_threads(os.cpu_count() or 1)
    env = make_env(scenario, num_envs=batch, device="cpu", continuous_actions=True, seed=0)
    env.reset()
    actions = [torch.rand(batch, 2) * 2 - 1 for _ in range(20)]
    env.step(actions)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        env.step(actions)
        steps += 1
    return steps * batch * 20 / (time.perf_counter() - start)


def _timed(step, seconds: float) -> float:
    """Calls of ``step`` per second (after one warm-up call), for at least ``seconds`` and 3 calls."""
    step()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or steps < 3:
        step()
        steps += 1
    return steps / (time.perf_counter() - start)


def bench_torchrl(batch: int, seconds: float) -> dict | None:
    """Env-only swarm-steps per second of three TorchRL-facing steps of ``batch`` swarms of 20 robots,
    with fixed random actions in [-1, 1]: the pipeline's own ``step`` (numpy), swarm_env.torchrl.SwarmEnv's
    ``step`` (the same pipeline behind TorchRL's EnvBase.step), each with and without the filter
    (gamma 5, sampled condition), and VMAS's TorchRL env (``torchrl.envs.libs.vmas.VmasEnv``) on the
    20-disc scenario. None: torchrl not installed."""
    try:
        import torch

        from swarm_env.torchrl import SwarmEnv
    except ImportError:
        return None
    out: dict = {"batch": batch}
    rng = np.random.default_rng(0)
    for label, gamma in (("filter", 5.0), ("no_filter", None)):
        env = SwarmEnv(batch_size=batch, gamma=gamma, max_episode_steps=10**9)
        env.set_seed(0)
        td = env.reset()
        actions = rng.uniform(-1.0, 1.0, (batch, 20, 2)).astype(np.float32)
        td["agents", "action"] = torch.from_numpy(actions)
        pipe, a64 = env.pipeline, actions.astype(np.float64)
        # the best of 3 interleaved rounds each: the machine is shared, and a round that another process
        # slowed must not decide the ratio
        ours, theirs = [], []
        for _ in range(3):
            ours.append(batch * _timed(lambda env=env, td=td: env.step(td), seconds / 3))
            theirs.append(batch * _timed(lambda pipe=pipe, a64=a64: pipe.step(a64), seconds / 3))
        out[f"torchrl_{label}"], out[f"pipeline_{label}"] = max(ours), max(theirs)
    scenario = _vmas_swarm()
    if scenario is not None:
        from torchrl.envs.libs.vmas import VmasEnv

        torch.set_num_threads(os.cpu_count() or 1)
        venv = VmasEnv(scenario=scenario, num_envs=batch, continuous_actions=True, device="cpu", seed=0)
        vtd = venv.reset()
        vtd["agents", "action"] = torch.rand(batch, 20, 2) * 2 - 1
        out["vmas_torchrl"] = max(batch * _timed(lambda: venv.step(vtd), seconds / 3) for _ in range(3))
    return out


def bench_daqp(n_states: int) -> dict | None:
    try:
        import daqp
    except ImportError:
        return None
    from swarm_env.cbf import qp
    from swarm_env.cbf.constraints import cbf_rows

    cfg = SwarmConfig.paper_case(1)
    rng = np.random.default_rng(0)
    core = SwarmCore(cfg, batch_size=n_states)
    core.reset(rng)
    vel = rng.normal(0.0, 2.0, core.positions.shape)
    u_nom = rng.uniform(-150.0, 150.0, core.positions.shape)
    rows = cbf_rows(cfg, core.positions, vel, np.full(n_states, 5.0), obstacle_distance=cfg.d_o, include_box=False)
    R, M = n_states * cfg.n_robots, rows.b.shape[-1]
    A, b = rows.A.reshape(R, M, 2), rows.b.reshape(R, M)
    valid, soft = rows.valid.reshape(R, M), np.zeros((R, M), dtype=bool)  # hard rows, as DAQP solves them
    u_hat = u_nom.reshape(R, 2)
    umax = float(cfg.u_max)
    qp.solve_batch(A[:10], b[:10], valid[:10], soft[:10], u_hat[:10], umax, 1e6, True)  # compile
    t0 = time.perf_counter()
    ours, status, _ = qp.solve_batch(A, b, valid, soft, u_hat, umax, 1e6, True)
    t_ours = time.perf_counter() - t0
    H = 2.0 * np.eye(2)
    c_time, wall, diffs, solved = 0.0, 0.0, [], 0
    for r in range(R):
        rows_r = A[r][valid[r]]
        m = len(rows_r)
        bu = np.concatenate([[umax, umax], b[r][valid[r]]])
        bl = np.concatenate([[-umax, -umax], np.full(m, -1e30)])
        sense = np.zeros(m + 2, dtype=np.int32)
        t0 = time.perf_counter()
        x, _, flag, info = daqp.solve(H, -2.0 * u_hat[r], np.ascontiguousarray(rows_r), bu, bl, sense)
        wall += time.perf_counter() - t0
        if flag == 1 and status[r] != 2:  # optimal for both (our status 2: relaxed/infeasible)
            c_time += info["solve_time"]
            solved += 1
            diffs.append(float(np.max(np.abs(np.asarray(x) - ours[r]))))
    return {
        "robot_qps": R,
        "both_optimal": solved,
        "daqp_c_solve_us": c_time / max(solved, 1) * 1e6,
        "daqp_python_call_us": wall / R * 1e6,
        "exact_batched_us": t_ours / R * 1e6,
        "max_abs_difference_N": max(diffs) if diffs else float("nan"),
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    seconds = 0.1 if args.quick else args.seconds
    out: dict = {"load_average_before": os.getloadavg()[0], "vmas": [], "daqp": None, "torchrl": None}
    batches = (1, 64) if args.quick else (1, 64, 1024, 4096)
    print(f"{'batch':>6} {'swarm-env':>14} {'VMAS':>14} {'ratio':>8}   (robot-steps/s, 20 discs)")
    # ours first, for every batch size: torch's idle worker threads would otherwise share the cores
    ours_all = {batch: bench_swarm_env(batch, seconds) for batch in batches}
    for batch in batches:
        ours = ours_all[batch]
        theirs = bench_vmas(batch, seconds)
        if theirs is None:
            print(f"{batch:>6} {ours:>14,.0f} {'not installed':>14}")
            continue
        out["vmas"].append({"batch": batch, "swarm_env": ours, "vmas": theirs, "ratio": ours / theirs})
        print(f"{batch:>6} {ours:>14,.0f} {theirs:>14,.0f} {ours / theirs:>8.1f}")
    t = bench_torchrl(64, seconds)
    if t is None:
        print("TorchRL: not installed (pip install -c constraints.txt '.[torchrl]')")
    else:
        out["torchrl"] = t
        print(f"TorchRL env-only, {t['batch']} swarms of 20 robots (swarm-steps/s):")
        for label in ("filter", "no_filter"):
            ours, pipe = t[f"torchrl_{label}"], t[f"pipeline_{label}"]
            ratio = pipe / ours
            print(f"  {label:>9}: SwarmEnv.step {ours:>10,.0f}  pipeline.step {pipe:>10,.0f}  (pipeline / SwarmEnv {ratio:.2f}x)")
        if "vmas_torchrl" in t:
            v = t["vmas_torchrl"]
            print(
                f"  VMAS VmasEnv.step {v:>10,.0f}   (SwarmEnv / VMAS: {t['torchrl_filter'] / v:.1f}x with the filter, "
                f"{t['torchrl_no_filter'] / v:.1f}x without)"
            )
    d = bench_daqp(20 if args.quick else 500)
    if d is None:
        print("DAQP: not installed (pip install daqp)")
    else:
        out["daqp"] = d
        print(
            f"QP (15), {d['robot_qps']} robot-QPs ({d['both_optimal']} optimal for both): exact solver batched "
            f"{d['exact_batched_us']:.2f} us, DAQP C solve {d['daqp_c_solve_us']:.2f} us "
            f"(ratio {d['daqp_c_solve_us'] / d['exact_batched_us']:.1f}), DAQP Python call "
            f"{d['daqp_python_call_us']:.1f} us; max |u_DAQP - u_exact| = {d['max_abs_difference_N']:.2e} N"
        )
    out["load_average_after"] = os.getloadavg()[0]
    print(f"load average: {out['load_average_before']:.2f} before, {out['load_average_after']:.2f} after")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
