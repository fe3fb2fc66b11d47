"""Matplotlib renderer (imported lazily: matplotlib is only needed when rendering)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.fields import NoField

try:
    import matplotlib  # noqa: F401 - fail early with the install hint
except ImportError as exc:  # pragma: no cover - matplotlib is a core dependency, kept lazy
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled('rendering needs matplotlib: pip install "swarm-env"  (or pip install matplotlib)') from exc


class SwarmRenderer:
    """Draws one swarm of a :class:`~swarm_env.core.SwarmCore`: robots, r_s discs, obstacles, field.

    Each robot is drawn with a disc of radius r_s / 2, so two discs overlap exactly when the pair is
    closer than the safe distance r_s. The background shows the attractant field c(x, t), arrows the
    robots' inputs.
    """

    def __init__(self, config: SwarmConfig, human: bool = False, size_px: int = 480) -> None:
        self.config = config
        self.human = human
        import matplotlib.pyplot as plt
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self._plt = plt
        dpi = 80
        if human:
            plt.ion()
            self.fig = plt.figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        else:
            self.fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(1, 1, 1)
        self._half = 0.0

    def draw(self, core: Any, index: int = 0, u: NDArray[np.float64] | None = None) -> NDArray[np.uint8] | None:
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        cfg = self.config
        ax = self.ax
        ax.clear()
        pos = core.positions[index]
        centre = 0.5 * (pos.min(axis=0) + pos.max(axis=0))
        half = max(0.5 * float(np.max(pos.max(axis=0) - pos.min(axis=0))) + 1.5, 3.0)
        for obs in cfg.obstacles:  # show obstacles near the swarm (within 3 m of its bounding box)
            p = np.asarray(obs.nearest_point(centre[None, None, :]))[0, 0]
            reach = float(np.max(np.abs(p - centre))) + 1.5
            if reach <= half + 3.0:
                half = max(half, reach)
        # the view only shrinks slowly, so videos do not jitter with every breath of the swarm
        half = max(half, 0.97 * self._half) if self._half else half
        self._half = half
        lo, hi = centre - half, centre + half
        if not isinstance(core.field, NoField):
            gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 64), np.linspace(lo[1], hi[1], 64))
            grid = np.stack([gx, gy], axis=-1).reshape(1, -1, 2)
            c = core.field.value(grid, core.time[index : index + 1]).reshape(64, 64)
            ax.imshow(c, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="Greens", alpha=0.5, aspect="auto")
        for obs in cfg.obstacles:
            artist = obs.patch() if hasattr(obs, "patch") else None
            if artist is not None:
                ax.add_artist(artist)
        discs = [Circle(tuple(p), cfg.r_s / 2) for p in pos]
        ax.add_collection(PatchCollection(discs, facecolor="tab:blue", edgecolor="navy", alpha=0.35))
        ax.plot(pos[:, 0], pos[:, 1], "o", color="navy", markersize=3)
        if u is not None and np.any(u):
            longest = max(float(np.linalg.norm(u, axis=1).max()), 1e-12)  # longest arrow: 0.6 r_c
            ax.quiver(
                pos[:, 0],
                pos[:, 1],
                u[:, 0],
                u[:, 1],
                color="tab:red",
                angles="xy",
                scale_units="xy",
                scale=longest / (0.6 * cfg.r_c),
                width=0.004,
            )
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"t = {core.time[index]:.2f} s   min distance = {core.min_distance()[index]:.3f} m")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        if self.human:
            self.fig.canvas.draw_idle()
            self._plt.pause(1e-3)
            return None
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())  # type: ignore[attr-defined]  # Agg canvas
        return np.ascontiguousarray(buf[..., :3])

    def close(self) -> None:
        if self.human:
            self._plt.close(self.fig)
