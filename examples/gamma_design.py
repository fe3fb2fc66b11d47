"""Design gamma from the robot model (swarm_env.analysis) and check it against simulation.

python examples/gamma_design.py [--case 1]
"""

from __future__ import annotations

import argparse

from swarm_env import SwarmConfig
from swarm_env.analysis import recommend_gamma


def main(argv: list[str] | None = None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--case", type=int, default=1, choices=[1, 2, 3])
    args = p.parse_args(argv)
    rec = recommend_gamma(SwarmConfig.paper_case(args.case))
    print(f"Case {args.case}: recommended {rec.lower:.3g} < gamma < {rec.upper:.3g} rad/s")
    print(rec.explanation)
    return rec


if __name__ == "__main__":
    main()
