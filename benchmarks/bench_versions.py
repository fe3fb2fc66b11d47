"""Is a slower sweep the machine or the code? Time one sweep at two commits, alternately, in one run.

    python benchmarks/bench_versions.py fdec77f            # Case 1 paper sweep: REV vs the working tree
    python benchmarks/bench_versions.py fdec77f --repeats 2 --case 3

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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rev", help="the commit to compare with the working tree")
    parser.add_argument("--case", type=int, default=1, choices=[1, 2, 3])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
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
                        [sys.executable, "-c", CHILD, str(args.case)],
                        env=env,
                        cwd=tmp,
                        capture_output=True,
                        text=True,
                        check=True,
                    )
                    print(
                        f"run {k + 1} {label:>14}: case {args.case} sweep {r.stdout.strip():>6} s "
                        f"(load {before:.2f} -> {os.getloadavg()[0]:.2f})",
                        flush=True,
                    )
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False, capture_output=True)


if __name__ == "__main__":
    main()
