"""Draw the README's picture: the paper's base model passing the `gap` task behind the CBF filter.

    python docs/make_picture.py                      # docs/gap.png (frames side by side)
    python docs/make_picture.py --gif docs/gap.gif   # also the GIF of the whole episode, which is
    # swarm-env render --policy base --task gap --gamma 5 --out docs/gap.gif --size 320 --every 10 --fps 10

Every frame is the package's own rendering (``parallel_env(..., render_mode="rgb_array")``,
:class:`swarm_env.rendering.SwarmRenderer`): robots with their r_s / 2 discs (two discs overlap exactly
when a pair is closer than r_s), the two wall segments, the source field in the background and the
applied forces as arrows, each disc coloured by how much the filter changed the robot's input.
Deterministic: seed 0, Case 1, gamma = 5, the sampled condition.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import swarm_env

HERE = Path(__file__).resolve().parent

#: ``swarm-env render``'s flags for the README's GIF (320 px, every 10th step at twice real time: ~350 KB).
GIF_FLAGS = ["--policy", "base", "--task", "gap", "--gamma", "5", "--size", "320", "--every", "10", "--fps", "10"]


def run_episode(gamma: float = 5.0, seed: int = 0, max_steps: int = 1000, every: int = 10) -> tuple[list[np.ndarray], dict]:
    """Step the base model behind the filter on the gap task; return every ``every``-th frame and a summary."""
    env = swarm_env.parallel_env(task="gap", render_mode="rgb_array", max_episode_steps=max_steps, gamma=gamma)
    policy = swarm_env.BaseModelPolicy()
    obs, infos = env.reset(seed=seed)
    frames = [env.render()]
    step, closest = 0, float(infos["robot_0"]["min_distance"])
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step(policy(obs, infos))
        step += 1
        closest = min(closest, float(infos["robot_0"]["min_distance"]))
        if step % every == 0 or not env.agents:
            frames.append(env.render())
    env.close()
    last = infos["robot_0"]
    summary = {"frames": len(frames), "steps": step, "passed": float(last["passed"]), "success": float(last["success"]),
               "min_distance": closest}  # fmt: skip
    return frames, summary


def strip(frames: list[np.ndarray], n: int, scale: int = 2) -> np.ndarray:
    """``n`` frames evenly spaced over the episode (first and last included), side by side, downscaled by ``scale``."""
    picks = np.linspace(0, len(frames) - 1, n).round().astype(int)
    return np.concatenate([frames[i][::scale, ::scale] for i in picks], axis=1)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(HERE / "gap.png"), help="PNG of the frames side by side (default docs/gap.png)")
    p.add_argument("--frames", type=int, default=4, help="frames in the PNG (default 4)")
    p.add_argument("--gif", default=None, help="also write the GIF of the episode here (swarm-env render, GIF_FLAGS)")
    p.add_argument("--max-steps", type=int, default=1000, help="episode length in control periods (default 1000)")
    args = p.parse_args(argv)
    from PIL import Image  # matplotlib's own dependency

    frames, summary = run_episode(max_steps=args.max_steps)
    Image.fromarray(strip(frames, args.frames)).save(args.out, optimize=True)
    if args.gif:
        from swarm_env.cli import main as swarm_env_main

        if swarm_env_main(["render", *GIF_FLAGS, "--steps", str(args.max_steps), "--out", args.gif]) != 0:
            raise SystemExit(f"swarm-env render failed to write {args.gif}")
    print(f"wrote {args.out}" + (f" and {args.gif}" if args.gif else "") + f": {summary}")
    return summary


if __name__ == "__main__":
    main()
