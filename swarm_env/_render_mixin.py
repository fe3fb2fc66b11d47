"""render()/close() shared by the PettingZoo and Gymnasium front ends (matplotlib imported lazily)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from numpy.typing import NDArray


class RenderMixin:
    """Needs ``render_mode``, ``config``, ``core``, ``_renderer`` and ``_last_u`` on the env."""

    render_mode: str | None
    config: Any
    core: Any
    _renderer: Any
    _last_u: NDArray[np.float64]

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from swarm_env.rendering import SwarmRenderer

            self._renderer = SwarmRenderer(self.config, human=self.render_mode == "human")
        return self._renderer.draw(self.core, 0, u=self._last_u[0])

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
