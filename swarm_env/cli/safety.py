"""``swarm-env safety``: the adversarial policies against the CBF filter."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm_env.cli._args import announce_compile, gammas


def cmd_safety(args: argparse.Namespace) -> int:
    from swarm_env.evaluation.safety import safety_markdown, safety_table

    gs = gammas(args.gammas) if args.gammas else [None, 0.5, 1.0, 5.0, 20.0, 100.0]
    for name, value in (("--seeds", args.seeds), ("--steps", args.steps)):
        if value < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {value}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    announce_compile()
    df = safety_table(args.case, gs, args.condition, seeds=range(args.seeds), steps=args.steps, progress=not args.no_progress)
    df.to_csv(out / "safety.csv", index=False)
    (out / "safety.md").write_text(safety_markdown(df))
    print(safety_markdown(df))
    print(f"wrote {out / 'safety.csv'} and {out / 'safety.md'}")
    return 0


def add_safety(sub: Any) -> None:
    sf = sub.add_parser(
        "safety",
        help="adversarial policies against the CBF filter: distances at and between samples, infeasible QPs",
        description="Run the five full-force adversaries (field, bang_bang, implode, rush, swap) behind each "
        "(case, gamma, condition) and without a filter; write safety.csv and safety.md.",
    )
    sf.add_argument("--case", type=int, nargs="+", default=[1, 2, 3], choices=[1, 2, 3], help="paper case(s) (default 1 2 3)")
    sf.add_argument("--gammas", nargs="+", metavar="G", help="CBF gammas; 'none' = no filter (default: none 0.5 1 5 20 100)")
    sf.add_argument("--condition", "--cbf-condition", nargs="+", choices=["paper", "sampled"], default=["paper", "sampled"])
    sf.add_argument("--seeds", type=int, default=3, help="perturbed starts per run (default 3)")
    sf.add_argument("--steps", type=int, default=300, help="control periods per run (default 300 = 6 s)")
    sf.add_argument("--out", default="results/safety", help="output folder (default results/safety)")
    sf.add_argument("--no-progress", action="store_true", help="no progress bar")
    sf.set_defaults(func=cmd_safety)
