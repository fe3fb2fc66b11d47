"""The paper's controller behind the CBF filter, on the PettingZoo env (Case 1, T_f = 8 s).

python examples/safe_base_model.py [--gamma 5] [--steps 1500] [--frames out.png]
"""

from __future__ import annotations

import argparse

import numpy as np

import swarm_env
from swarm_env.wrappers import CBFSafetyFilter


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--gamma", type=float, default=5.0, help="CBF parameter (default 5)")
    p.add_argument("--steps", type=int, default=1500, help="control periods (default 1500 = 30 s)")
    p.add_argument("--frames", default=None, help="save the last frame as PNG")
    args = p.parse_args(argv)
    config = swarm_env.SwarmConfig.paper_case(1, max_steps=args.steps)
    results = {}
    for name, env in {
        "no CBF": swarm_env.parallel_env(config, render_mode="rgb_array"),
        f"CBF gamma={args.gamma:g}": CBFSafetyFilter(swarm_env.parallel_env(config, render_mode="rgb_array"), gamma=args.gamma),
    }.items():
        policy = swarm_env.BaseModelPolicy()
        obs, infos = env.reset(seed=0)
        worst = np.inf
        while env.agents:
            obs, rewards, terms, truncs, infos = env.step(policy(obs, infos))
            worst = min(worst, infos["robot_0"]["min_distance"])
        results[name] = worst
        print(f"{name:<16} minimum inter-robot distance {worst:.4f} m (r_s = {config.r_s} m)")
        if args.frames:
            import PIL.Image

            PIL.Image.fromarray(env.render()).save(args.frames.replace(".png", f"_{name.split()[0]}.png"))
        env.close()
    return results


if __name__ == "__main__":
    main()
