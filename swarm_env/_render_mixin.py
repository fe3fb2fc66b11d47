"""render()/close() shared by the PettingZoo and Gymnasium front ends (matplotlib imported lazily)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray


def applied_forces(pipeline: Any, b: int) -> NDArray[np.float64]:
    """The input swarm b received on the last step (zeros right after a reset), (robots, 2)."""
    tr = pipeline.last_transition
    return tr.u_applied[b] if tr is not None else np.zeros((pipeline.n_robots, 2))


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
        return self._renderer.draw(self.pipeline.core, 0, u=applied_forces(self.pipeline, 0))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
