"""render()/close() shared by the PettingZoo and Gymnasium front ends, and what a frame shows of a
pipeline's swarm (also used by ``swarm-env render``)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray


def real_time_metadata(metadata: dict[str, Any], config: Any) -> dict[str, Any]:
    """An env's metadata with ``render_fps`` = 1 / T_c (one frame per control period plays in real
    time; ``gymnasium.wrappers.RecordVideo`` reads it), at least 1."""
    return {**metadata, "render_fps": max(round(1.0 / config.T_c), 1)}


def applied_forces(pipeline: Any, b: int) -> NDArray[np.float64]:
    """The input swarm b received on the last step (zeros right after a reset), (robots, 2)."""
    tr = pipeline.last_transition
    return tr.u_applied[b] if tr is not None else np.zeros((pipeline.n_robots, 2))


def filter_change(pipeline: Any, b: int) -> NDArray[np.float64]:
    """||u_safe - u_nominal|| (N) of every robot of swarm b on the last step, (robots,): the filter
    report's ``intervention`` times ``action_scale`` (zeros without the filter or right after a reset)."""
    tr = pipeline.last_transition
    if tr is None or tr.report is None or not tr.filtered[b]:
        return np.zeros(pipeline.n_robots)
    row = int(np.count_nonzero(tr.filtered[:b]))  # the report holds the filtered swarms' rows, in order
    return np.asarray(np.linalg.norm(tr.report.u_safe[row] - tr.u_nominal[b], axis=-1))


def frame_title(pipeline: Any, b: int) -> str:
    """Task, filter (gamma and condition, or none), time and minimum distance of swarm b."""
    core = pipeline.core
    gamma = pipeline.gamma[b]
    ctrl = "no filter" if np.isnan(gamma) else f"gamma = {gamma:g} ({pipeline.condition[b]})"
    return f"{pipeline.task.name}  {ctrl}  t = {core.time[b]:.2f} s  min d = {core.min_distance()[b]:.3f} m"


def draw_swarm(renderer: Any, pipeline: Any, b: int) -> NDArray[np.uint8] | None:
    """Swarm b's frame: applied inputs as arrows, discs coloured by the filter's change, the title."""
    return renderer.draw(
        pipeline.core, b, u=applied_forces(pipeline, b), intervention=filter_change(pipeline, b), title=frame_title(pipeline, b)
    )


class RenderMixin:
    """Needs ``render_mode``, ``config``, ``pipeline`` and ``_renderer`` on the env."""

    render_mode: str | None
    config: Any
    pipeline: Any
    _renderer: Any

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from swarm_env.rendering import SwarmRenderer

            self._renderer = SwarmRenderer(self.config, human=self.render_mode == "human")
        return draw_swarm(self._renderer, self.pipeline, 0)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
