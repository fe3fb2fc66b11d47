"""Training throughput of the two SB3 routes behind the CBF filter (robot-steps per second), in one run.

    python benchmarks/bench_rl.py            # 200k robot-steps of PPO per route, gap task, gamma 5 (sampled)
    python benchmarks/bench_rl.py --quick    # smoke test
    python benchmarks/bench_rl.py --compare 98f527b --repeats 2   # that commit and this tree, alternately
    python benchmarks/bench_rl.py --compare 98f527b --train-defaults   # PPO with each tree's TrainConfig sizes

* robot slots (``RobotSlotVecEnv``): one policy shared by all robots, a slot per robot;
* swarm slots (``SwarmSlotVecEnv``): the centralized SwarmCBF-v0 policy, a slot per swarm.

Both step one batched pipeline of ``--num-swarms`` swarms; "env only" steps it with the base model's
actions (no learning), "PPO" is ``model.learn`` at fixed settings (n_steps 64, minibatch 2048, 5 epochs;
torch 1 thread), the same for every tree.
``--compare REV`` checks REV out into a temporary git worktree and runs this script for REV and for
the working tree in turn (PYTHONPATH switched, same interpreter), ``--repeats`` times, with the load
average before and after each run: a change of machine load hits both alike.

``--train-defaults`` measures the robot-slot route with each tree's own ``TrainConfig`` sizes: the
number of swarms and PPO's rollout length, minibatch, epochs (and ``target_kl`` where the tree has
it), VecNormalize on, instead of the fixed settings above. The rest is not the train command's: gamma
5 rather than a range, no intervention penalty, SB3's initial log std, no warm start.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny budget, for smoke tests")
    p.add_argument("--timesteps", type=int, default=200_000, help="robot-steps of PPO per route")
    p.add_argument("--num-swarms", type=int, default=8)
    p.add_argument("--json", default=None, help="also write the figures (and the load average) to this JSON file")
    p.add_argument("--compare", default=None, metavar="REV", help="also measure this commit (a git worktree), alternately")
    p.add_argument("--repeats", type=int, default=1, help="runs per tree with --compare")
    p.add_argument("--train-defaults", action="store_true", help="PPO (robot slots) with the tree's own TrainConfig sizes")
    args = p.parse_args(argv)
    if args.compare:
        child = ["--timesteps", str(args.timesteps), "--num-swarms", str(args.num_swarms)] + ["--quick"] * args.quick
        return compare(args.compare, args.repeats, child + ["--train-defaults"] * args.train_defaults)
    if args.train_defaults:
        return train_defaults(args)
    import torch
    from stable_baselines3 import PPO

    from swarm_env.rl import RobotSlotVecEnv, SwarmSlotVecEnv
    from swarm_env.tasks import GapTask

    torch.set_num_threads(1)
    steps = 2_000 if args.quick else args.timesteps
    swarms = 1 if args.quick else args.num_swarms
    out: dict[str, float] = {}
    print(f"{'route':<14}{'env only':>16}{'PPO':>16}   robot-steps/s, {swarms} swarms of 20 robots, gap task")
    for name, cls in (("robot slots", RobotSlotVecEnv), ("swarm slots", SwarmSlotVecEnv)):
        env = cls(swarms, task=GapTask(), gamma=5.0, max_episode_steps=1000)
        env.seed(0)
        env.reset()
        for _ in range(3):  # numba compiles (or loads its cache) on the first steps: not timed
            env.step(env.reference_actions())
        env.reset()
        t, n = time.perf_counter(), 0
        while n < steps:
            env.step(env.reference_actions())
            n += swarms * 20
        env_rate = n / (time.perf_counter() - t)
        env.reset()
        robots = cls is RobotSlotVecEnv
        n_steps, batch = (64, 2048) if robots else (256, 256)
        batch = min(batch, n_steps * env.num_envs)  # a minibatch no larger than the rollout (tiny budgets)
        model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=batch, n_epochs=5, seed=0, device="cpu")
        per_call = env.num_envs * (20 if cls is SwarmSlotVecEnv else 1)  # robot-steps per env step
        t = time.perf_counter()
        model.learn(max(steps // per_call * env.num_envs, model.n_steps * env.num_envs))
        ppo_rate = model.num_timesteps * (20 if cls is SwarmSlotVecEnv else 1) / (time.perf_counter() - t)
        out[f"{name} env robot-steps/s"] = env_rate
        out[f"{name} PPO robot-steps/s"] = ppo_rate
        print(f"{name:<14}{env_rate:>16,.0f}{ppo_rate:>16,.0f}")
    print(f"load average: {_write_json(args.json, out)}")
    return out


def _write_json(path: str | None, figures: dict[str, float]) -> str:
    """The load average now; with ``path``, the figures and it written there as JSON."""
    load = os.getloadavg()
    text = f"{load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (1, 5, 15 min)"
    if path:
        with open(path, "w") as fh:
            json.dump({**figures, "load_average": text}, fh, indent=1)
    return text


def train_defaults(args: argparse.Namespace) -> dict[str, float]:
    """Robot-slot PPO throughput with this tree's ``TrainConfig`` sizes (gap task, gamma 5)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from swarm_env.rl import RobotSlotVecEnv
    from swarm_env.tasks import GapTask
    from swarm_env.training import TrainConfig

    torch.set_num_threads(1)
    d = TrainConfig()
    swarms = 1 if args.quick else d.num_swarms
    steps = 2_000 if args.quick else args.timesteps
    env = RobotSlotVecEnv(swarms, task=GapTask(), gamma=5.0, max_episode_steps=1000)
    env.seed(0)
    venv = VecNormalize(env, gamma=0.99)
    rollout = d.n_steps * env.num_envs
    extra = {"target_kl": d.target_kl} if hasattr(d, "target_kl") else {}
    model = PPO("MlpPolicy", venv, n_steps=d.n_steps, batch_size=min(d.batch_size, rollout), n_epochs=d.n_epochs,
                seed=0, device="cpu", **extra)  # fmt: skip
    venv.reset()
    for _ in range(3):  # numba compiles (or loads its cache) on the first steps: not timed
        venv.step(env.reference_actions() * 0.0)
    t = time.perf_counter()
    model.learn(max(steps, rollout))
    rate = model.num_timesteps / (time.perf_counter() - t)
    print(f"PPO with the TrainConfig sizes ({swarms} swarms, n_steps {d.n_steps}, minibatch {d.batch_size}, "
          f"{d.n_epochs} epochs{', target_kl ' + str(d.target_kl) if extra else ''}): {rate:,.0f} robot-steps/s")  # fmt: skip
    out = {"train-defaults PPO robot-steps/s": rate}
    _write_json(args.json, out)
    return out


def compare(rev: str, repeats: int, child: list[str]) -> dict[str, float]:
    """Run this script with the arguments ``child`` for ``rev`` and for the working tree, alternately."""
    if repeats < 1:
        raise SystemExit(f"--repeats must be >= 1, got {repeats}")
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), rev], check=True, capture_output=True)
        try:
            for k in range(repeats):
                for label, tree in ((rev, old), ("working tree", ROOT)):
                    env = {**os.environ, "PYTHONPATH": str(tree)}
                    before = os.getloadavg()[0]
                    res = Path(tmp) / "res.json"
                    cmd = [sys.executable, str(Path(__file__).resolve()), *child, "--json", str(res)]
                    r = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True)
                    if r.returncode:
                        raise SystemExit(f"the run at {label} failed:\n{r.stderr}")
                    got = json.loads(res.read_text())
                    figures = "  ".join(
                        f"{key.replace(' robot-steps/s', '')} {v:,.0f}" for key, v in got.items() if key != "load_average"
                    )
                    print(f"run {k + 1} {label:>14}: {figures} (load {before:.2f} -> {os.getloadavg()[0]:.2f})", flush=True)
                    out.update({f"{label} {key}": v for key, v in got.items() if key != "load_average"})
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False, capture_output=True)
    return out


if __name__ == "__main__":
    main()
