"""Is a slower sweep the machine or the code? Time one sweep at two commits, alternately, in one run.

    python benchmarks/bench_versions.py fdec77f            # Case 1 paper sweep: REV vs the working tree
    python benchmarks/bench_versions.py fdec77f --repeats 2 --case 3
    python benchmarks/bench_versions.py b5b3d62 --what core   # the core at batch 4096 x 20 instead
    python benchmarks/bench_versions.py HEAD --what slice --case 2   # one sweep batch, as a worker runs it
    python benchmarks/bench_versions.py HEAD --what slice --batch 160   # the size of most sweep batches

Checks REV out into a temporary git worktree and runs the same command for REV and for the current
tree (PYTHONPATH switched, same interpreter and dependencies), alternating ``--repeats`` times so
that a change of machine load hits both alike. Each run warms numba up first (its compile is not
timed). Prints the wall times and the load average around each.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHILD = """
import os, sys, time
from swarm_env.evaluation import frequency_sweep
case = int(sys.argv[1])
frequency_sweep(case=case, omegas=[5.0], trials=1, progress=False, min_time=1.0)  # warm-up
t = time.perf_counter()
frequency_sweep(case=case, progress=False)
print(f"{time.perf_counter() - t:.1f}")
"""


CHILD_CORE = """
import time, numpy as np
from swarm_env import SwarmConfig, SwarmCore
from swarm_env.base_model import base_forces
core = SwarmCore(SwarmConfig.paper_case(1), batch_size=4096)
core.reset(np.random.default_rng(0))
for _ in range(3):
    core.step(base_forces(core).total)
n, t = 0, time.perf_counter()
while time.perf_counter() - t < 5.0:
    core.step(base_forces(core).total)
    n += 1
print(f"{n * 4096 * 20 / (time.perf_counter() - t) / 1e6:.2f}")
"""

# one batch of the sweep as a worker process runs it (one numba thread): the first --batch runs of
# 1500 steps (omegas >= 0.72; 1024 is that batch, 160 the size of most others), 1024 x 200 swarm-steps
# of them at any batch size (200 steps of 1024 swarms, 1280 of 160), through the sweep's own simulate()
CHILD_SLICE = """
import os
os.environ["NUMBA_NUM_THREADS"] = "1"
import math, sys, time, numpy as np
from swarm_env import SwarmConfig
from swarm_env.evaluation import DEFAULT_OMEGAS, paper_controllers
from swarm_env.evaluation.sweep import initial_positions, simulate
cfg = SwarmConfig.paper_case(int(sys.argv[1]))
runs = [(c, w, tr) for w in DEFAULT_OMEGAS if w > 0.7 for c in paper_controllers().values() for tr in range(20)]
runs = runs[: int(sys.argv[2])]
ctrls = [c for c, _, _ in runs]
periods = np.array([2 * math.pi / w for _, w, _ in runs])
pos0 = np.stack([initial_positions(cfg, 0, tr) for _, _, tr in runs])
simulate(cfg, ctrls, periods, pos0, 3)  # warm-up
t = time.perf_counter()
steps = 200 * 1024 // len(runs)
simulate(cfg, ctrls, periods, pos0, steps)
print(f"{len(runs) * steps * cfg.n_robots / (time.perf_counter() - t) / 1e6:.2f}")
"""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rev", help="the commit to compare with the working tree")
    parser.add_argument("--case", type=int, default=1, choices=[1, 2, 3])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument(
        "--what",
        choices=["sweep", "core", "slice"],
        default="sweep",
        help="a Case sweep, the core at batch 4096 x 20, or one sweep batch (--batch swarms, 1024 x 200 swarm-steps, one thread)",
    )
    parser.add_argument("--batch", type=int, default=1024, help="swarms in the --what slice batch (the sweep's are 1024 and 160)")
    args = parser.parse_args(argv)
    if not 1 <= args.batch <= 1024:
        parser.error(f"--batch must be 1..1024 (the sweep's largest batch), got {args.batch}")
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), args.rev], check=True, capture_output=True
        )
        try:
            for k in range(args.repeats):
                for label, tree in ((args.rev, old), ("working tree", ROOT)):
                    env = {**os.environ, "PYTHONPATH": str(tree)}
                    before = os.getloadavg()[0]
                    r = subprocess.run(
                        [
                            sys.executable,
                            "-c",
                            {"sweep": CHILD, "core": CHILD_CORE, "slice": CHILD_SLICE}[args.what],
                            str(args.case),
                            str(args.batch),
                        ],
                        env=env,
                        cwd=tmp,
                        capture_output=True,
                        text=True,
                    )
                    if r.returncode:
                        raise SystemExit(f"the run at {label} failed:\n{r.stderr}")
                    what = f"case {args.case} sweep {r.stdout.strip():>6} s"
                    if args.what == "core":
                        what = f"core batch 4096 x 20: {r.stdout.strip():>6} M robot-steps/s"
                    if args.what == "slice":
                        what = f"case {args.case} sweep batch of {args.batch}: {r.stdout.strip():>6} M robot-steps/s"
                    print(f"run {k + 1} {label:>14}: {what} (load {before:.2f} -> {os.getloadavg()[0]:.2f})", flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False, capture_output=True)


if __name__ == "__main__":
    main()
