"""``swarm-env render``: one episode of a controller as a video (mp4 or GIF).

The episode runs as ``evaluate`` runs it (the same controllers, the one rollout loop
:func:`swarm_env.rollout.rollout` with :class:`~swarm_env.rollout.controller_actions`), one swarm;
each frame is :class:`swarm_env.rendering.SwarmRenderer`'s: robots with their r_s / 2 discs coloured
by how much the filter changed their input this step, walls, the field, the applied inputs, and a
title with the task, gamma and time. mp4 needs the ``video`` extra (imageio with its ffmpeg); GIF
only Pillow.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from swarm_env.cli._args import announce_compile, gamma_or_none

#: What --out may end in.
FORMATS = (".mp4", ".gif")


def _check_args(args: argparse.Namespace) -> tuple[Path, float | None]:
    """The output path and gamma, after checking every number and the file type (before any work)."""
    out = Path(args.out)
    if out.suffix.lower() not in FORMATS:
        raise argparse.ArgumentTypeError(f"--out must end in {' or '.join(FORMATS)}, got {str(out)!r}")
    if out.is_dir():
        raise argparse.ArgumentTypeError(f"--out {out} is a folder, not a file")
    for flag, value, low in (("--steps", args.steps, 1), ("--every", args.every, 1), ("--size", args.size, 64)):
        if value is not None and value < low:
            raise argparse.ArgumentTypeError(f"{flag} must be >= {low}, got {value}")
    if args.size % 16:
        raise argparse.ArgumentTypeError(f"--size must be a multiple of 16 (encoders work in 16-pixel blocks), got {args.size}")
    if args.fps is not None and not args.fps > 0:
        raise argparse.ArgumentTypeError(f"--fps must be > 0, got {args.fps:g}")
    if out.suffix.lower() == ".mp4":
        _mp4_writer_module()  # a missing encoder is said before the episode runs
    return out, gamma_or_none(args.gamma)


def _mp4_writer_module() -> Any:
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401 - the ffmpeg binary imageio writes mp4 with
    except ImportError:
        raise argparse.ArgumentTypeError(
            'writing .mp4 needs the video extra: pip install -c constraints.txt -e ".[video]" (or write a .gif)'
        ) from None
    return imageio


def _episode(args: argparse.Namespace, gamma: float | None) -> tuple[Any, Any, Any]:
    """The controller, the one-swarm pipeline it runs on, and the episode length."""
    from swarm_env.cli.train import _load_controller, _parse_policies
    from swarm_env.config import SwarmConfig
    from swarm_env.evaluation.episodes import _default_case, _default_task, observing_task
    from swarm_env.pipeline import SwarmPipeline
    from swarm_env.tasks import make_task
    from swarm_env.training import TASK_EPISODE_STEPS

    (spec,) = _parse_policies([args.policy]).values()
    try:
        c = _load_controller(spec)
    except (FileNotFoundError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f"--policy: {exc}") from None
    config = SwarmConfig.resolve(_default_case([c]) if args.case is None else args.case)
    task = make_task(_default_task([c]) if args.task is None else args.task, config)
    task = observing_task(task, [c.policy])  # what the policy reads, on any task (as in evaluate)
    steps = args.steps or TASK_EPISODE_STEPS.get(task.name, 500)
    pipe = SwarmPipeline(
        config,
        task,
        gamma=gamma,
        condition=args.condition or c.condition or "sampled",
        residual=c.residual or c.policy == "base",
        max_episode_steps=steps,
    )
    return c, pipe, steps


#: Colours of a GIF's palette (one for all frames).
GIF_COLOURS = 32


class _Writer:
    """Frames to an mp4 (streamed to ffmpeg) or a GIF (kept, then written with one palette)."""

    def __init__(self, out: Path, fps: float, keep: Any = None) -> None:
        self.out, self.fps, self.frames = out, fps, 0
        self.keep = keep  # colours (k, 3) the GIF palette must hold (SwarmRenderer.key_colours)
        self._gif: list[Any] = []
        self._mp4 = None
        if out.suffix.lower() == ".mp4":
            self._mp4 = _mp4_writer_module().get_writer(out, fps=fps, codec="libx264", quality=7, macro_block_size=16)

    def add(self, frame: Any) -> None:
        self.frames += 1
        if self._mp4 is not None:
            self._mp4.append_data(frame)
            return
        self._gif.append(frame)

    def close(self) -> None:
        if self._mp4 is not None:
            self._mp4.close()
        elif self._gif:
            import numpy as np
            from PIL import Image

            # One palette for every frame (from up to 16 frames across the episode), without dithering:
            # pixels that do not change keep their index, so each frame stores little more than the robots.
            picks = np.linspace(0, len(self._gif) - 1, min(len(self._gif), 16)).round().astype(int)
            tiles = [self._gif[i][::2, ::2] for i in picks]
            keep = np.zeros((0, 3), dtype=np.uint8) if self.keep is None else np.asarray(self.keep, dtype=np.uint8)
            mosaic = Image.fromarray(np.ascontiguousarray(np.concatenate(tiles, axis=0)))
            cut = mosaic.quantize(colors=GIF_COLOURS - len(keep), method=Image.Quantize.MEDIANCUT).getpalette() or []
            palette = Image.new("P", (1, 1))
            palette.putpalette(keep.reshape(-1).tolist() + cut[: 3 * (GIF_COLOURS - len(keep))])
            images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in self._gif]
            duration = max(round(1000 / self.fps / 10) * 10, 20)  # GIF delays are in 1/100 s; players floor them at 20 ms
            images[0].save(self.out, save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=True)


def cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from swarm_env._render_mixin import draw_swarm
    from swarm_env.rendering import SwarmRenderer
    from swarm_env.rollout import StepRecord, controller_actions, rollout

    out, gamma = _check_args(args)
    c, pipe, steps = _episode(args, gamma)
    fps = args.fps or 1.0 / (pipe.config.T_c * args.every)  # default: real time
    out.parent.mkdir(parents=True, exist_ok=True)
    announce_compile()
    renderer = SwarmRenderer(pipe.config, size_px=args.size)
    obs, _ = pipe.reset(seed=args.seed)
    writer = _Writer(out, fps, keep=renderer.key_colours())
    writer.add(draw_swarm(renderer, pipe, 0))
    worst = {"min_distance": float(pipe.core.min_distance()[0]), "cost": 0.0, "success": float("nan")}

    def record(step: StepRecord) -> None:
        assert step.infos is not None  # rollout(..., rewards=True)
        worst["min_distance"] = min(worst["min_distance"], float(step.infos.swarm["min_distance"][0]))
        worst["cost"] += float(step.infos.swarm["cost"][0])
        worst["success"] = float(step.infos.swarm.get("success", np.full(1, np.nan))[0])
        done = bool(step.terminated[0] or step.truncated[0])  # type: ignore[index]
        if (step.k + 1) % args.every == 0 or done:
            writer.add(draw_swarm(renderer, pipe, 0))

    act = controller_actions([c], pipe.n_robots)
    try:
        taken = rollout(pipe, act, steps, rewards=True, obs=obs, on_step=record, until_done=True)
    finally:
        writer.close()
    print(
        f"wrote {out}: {writer.frames} frames of {args.size} px at {fps:g} frames/s, {taken} steps of {c.name} on "
        f"{pipe.task.name} ({'no filter' if gamma is None else f'gamma = {gamma:g}'}); min distance "
        f"{worst['min_distance']:.3f} m, total cost {worst['cost']:g}, success {worst['success']:.2f}"
    )
    return 0


def add_render(sub: Any) -> None:
    r = sub.add_parser(
        "render",
        help="one episode of a controller as a video (mp4 or GIF)",
        description="Run one episode (a policy as in evaluate: base, random, field, field+base, convoy, convoy+base, "
        "dock, dock+base, a run folder or model .zip) and write its frames: robots with their r_s / 2 discs "
        "coloured by the filter's change of their input, walls, the field, the applied inputs. mp4 needs the video "
        "extra; GIF only Pillow.",
    )
    r.add_argument(
        "--policy",
        default="base",
        help="NAME=RUN_DIR, a run folder or .zip, base, random, field, field+base, convoy, convoy+base, dock, dock+base "
        "(default base)",
    )
    r.add_argument("--task", default=None, choices=["gap", "periodic", "source"], help="task (default: the run's, else gap)")
    r.add_argument("--gamma", default="5", help="CBF gamma, or 'none' for no filter (default 5)")
    r.add_argument("--condition", "--cbf-condition", choices=["paper", "sampled"], default=None,
                   help="CBF condition (default: the run's own, else sampled)")  # fmt: skip
    r.add_argument("--case", type=int, choices=[1, 2, 3], default=None, help="paper case (default: the run's own, else 1)")
    r.add_argument("--steps", type=int, default=None, help="episode length (default: gap 1000, others 500)")
    r.add_argument("--seed", type=int, default=0, help="seed of the start state (default 0)")
    r.add_argument("--every", type=int, default=1, help="draw every N-th step (default 1)")
    r.add_argument("--fps", type=float, default=None, help="frames per second of the video (default: real time, 1 / (T_c every))")
    r.add_argument("--size", type=int, default=480, help="frame width and height in pixels, a multiple of 16 (default 480)")
    r.add_argument("--out", required=True, help="the video: a .mp4 or .gif file")
    r.set_defaults(func=cmd_render)
