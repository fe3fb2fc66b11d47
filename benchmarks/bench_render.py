"""Frame rate of the renderer (what ``swarm-env render`` and ``render_mode="rgb_array"`` draw).

    python benchmarks/bench_render.py            # 20 robots on the gap task, 480 and 320 px
    python benchmarks/bench_render.py --quick    # a few frames (smoke test)

The swarm is Case 1 (20 robots) on the gap task behind the filter (gamma = 5), stepped with the
base model so that walls, field, arrows and the filter's colours are all drawn. "draw" times
:func:`swarm_env._render_mixin.draw_swarm` alone (the frame as an array); "draw + mp4" adds
encoding it into an mp4 (imageio-ffmpeg, if the ``video`` extra is installed); "episode" is the
whole ``swarm-env render`` loop per frame (step, draw, encode). The load average is printed with
the figures: the machine may be shared.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from swarm_env._render_mixin import draw_swarm
from swarm_env.pipeline import SwarmPipeline
from swarm_env.rendering import SwarmRenderer


def _pipeline() -> SwarmPipeline:
    pipe = SwarmPipeline(task="gap", gamma=5.0, residual=True)
    pipe.reset(seed=0)
    for _ in range(300):  # into the opening: the filter acts, the view holds the walls
        pipe.step(np.zeros((1, pipe.n_robots, 2)))
    return pipe


def _rate(fn, frames: int) -> float:
    fn()  # warm-up (fonts, lookup tables)
    t = time.perf_counter()
    for _ in range(frames):
        fn()
    return frames / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> dict[str, float]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=200, help="frames per measurement (default 200)")
    p.add_argument("--quick", action="store_true", help="5 frames, 160 px")
    args = p.parse_args(argv)
    frames, sizes = (5, [160]) if args.quick else (args.frames, [480, 320])
    pipe = _pipeline()
    out: dict[str, float] = {}
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; 20 robots, gap task, gamma 5")
    for size in sizes:
        renderer = SwarmRenderer(pipe.config, size_px=size)
        out[f"draw {size}px"] = _rate(lambda r=renderer: draw_swarm(r, pipe, 0), frames)
        try:
            import imageio.v2 as imageio
        except ImportError:
            imageio = None
        if imageio is not None:
            with tempfile.TemporaryDirectory() as tmp:
                writer = imageio.get_writer(Path(tmp) / "bench.mp4", fps=50, codec="libx264", quality=7)
                out[f"draw + mp4 {size}px"] = _rate(lambda r=renderer, w=writer: w.append_data(draw_swarm(r, pipe, 0)), frames)
                writer.close()
        out[f"episode (step + draw) {size}px"] = _rate(
            lambda r=renderer: (pipe.step(np.zeros((1, pipe.n_robots, 2))), draw_swarm(r, pipe, 0)), frames
        )
    for name, fps in out.items():
        print(f"{name:<32} {fps:8.1f} frames/s")
    return out


if __name__ == "__main__":
    main()
