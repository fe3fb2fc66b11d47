"""Frame renderer: one swarm as an RGB image, rasterized with Pillow (fast enough to record videos).

Pillow comes with matplotlib (a core dependency). Frames are drawn with Pillow's ``ImageDraw``
rather than a matplotlib figure: a figure redraws its axes, ticks and text every frame (about
15 frames/s for 20 robots), where rasterizing discs, lines and a small field image directly takes
a few milliseconds (``benchmarks/bench_render.py`` measures it). The ``"human"`` mode shows the
frames in a matplotlib window.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm_env.config import SwarmConfig
from swarm_env.fields import NoField

__all__ = ["SwarmRenderer"]

_BLUE = np.array([31.0, 119.0, 180.0])  # robots the filter left alone (matplotlib's tab:blue)
_RED = np.array([214.0, 39.0, 40.0])  # robots whose input the filter changed by >= intervention_scale
_GREY, _DOT, _ARROW = (90, 90, 90, 255), (20, 30, 70, 255), (200, 30, 30, 255)  # obstacles, robot centres, inputs
_GRID = 48  # field samples per side of the view (bilinear upsampling smooths them)
_SUPERSAMPLE = 2  # draw at twice the size, then halve: anti-aliased edges at a small cost


class SwarmRenderer:
    """Draws one swarm of a :class:`~swarm_env.core.SwarmCore`: robots, r_s discs, obstacles, field.

    Each robot is drawn with a disc of radius r_s / 2, so two discs overlap exactly when the pair is
    closer than the safe distance r_s. The background shows the attractant field c(x, t) (darker
    green: higher), red arrows the robots' inputs, grey the obstacles. A disc's colour shows how
    much the safety filter changed the robot's input this step, ||u_safe - u_nominal||: blue for
    nothing, red from ``intervention_scale`` newtons on (default u_max / 20, 10 N for the paper's
    swarm, about the largest change the filter makes to the base model on the gap task; the legend
    at the bottom says it). The view moves only when the swarm nears its edge (or
    fills too little of it), so videos do not jitter with every breath of the swarm.

    Args:
        config: the swarm's configuration (r_s, r_c, obstacles).
        human: show the frames in a matplotlib window (``draw`` then returns None).
        size_px: width and height of a frame in pixels (>= 64).
        intervention_scale: the filter change (N) drawn fully red (> 0).
    """

    def __init__(
        self, config: SwarmConfig, human: bool = False, size_px: int = 480, intervention_scale: float | None = None
    ) -> None:
        if isinstance(size_px, bool) or not isinstance(size_px, int | np.integer) or size_px < 64:
            raise ValueError(f"size_px must be an int >= 64, got {size_px!r}")
        scale = (config.u_max or 200.0) / 20 if intervention_scale is None else float(intervention_scale)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"intervention_scale must be > 0 (newtons), got {intervention_scale!r}")
        from matplotlib import colormaps
        from PIL import ImageFont

        self.config = config
        self.human = human
        self.size = int(size_px)
        self.intervention_scale = scale
        # the field's colour map as a lookup table, blended half with white as the background
        self._lut = (255 * (0.5 + 0.5 * colormaps["Greens"](np.linspace(0.0, 1.0, 256))[:, :3])).astype(np.uint8)
        px = self.size * _SUPERSAMPLE
        self._title_px = max(px // 30, 12)
        self._font = ImageFont.load_default(size=self._title_px)
        self._small = ImageFont.load_default(size=max(self._title_px * 4 // 5, 10))
        self._centre, self._half = np.zeros(2), 0.0
        self._window: Any = None

    # ------------------------------------------------------------------ the view
    def _view(self, pos: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
        """Centre and half-width (m) of the square view: the swarm with a margin, and nearby obstacles.

        The view stays where it is while every robot is at least 0.75 m inside it and the swarm
        fills enough of it, and jumps to the swarm otherwise (with 15 % to spare): a camera that
        follows every step blurs the motion and makes every pixel of a video change each frame."""
        centre = 0.5 * (pos.min(axis=0) + pos.max(axis=0))
        half = max(0.5 * float(np.max(pos.max(axis=0) - pos.min(axis=0))) + 1.5, 3.0)
        for obs in self.config.obstacles:  # show obstacles near the swarm (within 3 m of its bounding box)
            p = np.asarray(obs.nearest_point(centre[None, None, :]))[0, 0]
            reach = float(np.max(np.abs(p - centre))) + 1.5
            if reach <= half + 3.0:
                half = max(half, reach)
        if self._half:
            inside = float(np.max(np.abs(pos - self._centre))) <= self._half - 0.75
            if inside and half >= 0.6 * self._half:
                return self._centre, self._half
        self._centre, self._half = centre, 1.15 * half
        return self._centre, self._half

    def _background(self, core: Any, index: int, lo: NDArray[np.float64], hi: NDArray[np.float64], px: int) -> Any:
        """The field over the view (normalized to its range there, as an image plot would) as a Pillow image."""
        from PIL import Image

        if isinstance(core.field, NoField):
            return Image.new("RGB", (px, px), (255, 255, 255))
        xs = np.linspace(lo[0], hi[0], _GRID)
        ys = np.linspace(hi[1], lo[1], _GRID)  # image rows run from the top (high y) down
        gx, gy = np.meshgrid(xs, ys)
        c = core.field.value(np.stack([gx, gy], axis=-1).reshape(1, -1, 2), core.time[index : index + 1]).reshape(_GRID, _GRID)
        span = float(c.max() - c.min())
        level = np.zeros(c.shape, dtype=np.int64) if span <= 0 else np.round(255 * (c - c.min()) / span).astype(np.int64)
        # smooth at the frame's final resolution, then nearest-neighbour up to the supersampled one
        smooth = Image.fromarray(self._lut[level]).resize((px // _SUPERSAMPLE,) * 2, Image.Resampling.BILINEAR)
        return smooth.resize((px, px), Image.Resampling.NEAREST)

    # ------------------------------------------------------------------ drawing
    def draw(
        self,
        core: Any,
        index: int = 0,
        u: NDArray[np.float64] | None = None,
        intervention: NDArray[np.float64] | None = None,
        title: str | None = None,
    ) -> NDArray[np.uint8] | None:
        """Swarm ``index`` of ``core`` as an RGB frame (size_px, size_px, 3) uint8 (None in human mode).

        ``u``: the robots' inputs (robots, 2), drawn as arrows (the longest 0.6 r_c long);
        ``intervention``: how much the filter changed each robot's input (robots,), newtons;
        ``title``: the line above the view (default: time and minimum distance).
        """
        from PIL import Image, ImageDraw

        cfg = self.config
        pos = np.asarray(core.positions[index], dtype=np.float64)
        centre, half = self._view(pos)
        lo, hi = centre - half, centre + half
        px = self.size * _SUPERSAMPLE
        top = self._title_px + 8  # the title band
        area = px - top  # the view is a square of area x area pixels, centred below the band
        scale = area / (2 * half)  # pixels per metre

        def to_px(p: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.stack([(p[..., 0] - lo[0]) * scale, (hi[1] - p[..., 1]) * scale], axis=-1)

        view = self._background(core, index, lo, hi, area)  # drawn on, then pasted: nothing leaves the view
        draw = ImageDraw.Draw(view, "RGBA")  # RGBA fills blend onto the RGB image
        self._draw_obstacles(draw, to_px, scale, lo, hi)
        centres = to_px(pos)
        r = cfg.r_s / 2 * scale
        colours = self._colours(len(pos), intervention)
        for (x, y), col in zip(centres.tolist(), colours):
            draw.ellipse((x - r, y - r, x + r, y + r), fill=(*col, 150), outline=(*col, 255), width=_SUPERSAMPLE)
        dot = max(1.5 * _SUPERSAMPLE, 0.06 * r)
        for x, y in centres.tolist():
            draw.ellipse((x - dot, y - dot, x + dot, y + dot), fill=_DOT)
        if u is not None and np.any(u):
            self._draw_arrows(draw, centres, np.asarray(u, dtype=np.float64), scale)
        self._draw_legend(draw, area, scale)
        img = Image.new("RGB", (px, px), (255, 255, 255))
        img.paste(view, ((px - area) // 2, top))
        text = title if title is not None else f"t = {core.time[index]:.2f} s   min distance = {core.min_distance()[index]:.3f} m"
        ImageDraw.Draw(img).text((px // 2, top // 2 + 2), text, fill=(0, 0, 0), font=self._font, anchor="mm")
        frame = np.asarray(img.reduce(_SUPERSAMPLE))
        if self.human:
            self._show(frame)
            return None
        return frame

    @staticmethod
    def ramp(n: int = 16) -> NDArray[np.uint8]:
        """``n`` colours of the intervention scale, from none (blue) to full (red), (n, 3) uint8."""
        w = np.linspace(0.0, 1.0, n)[:, None]
        return ((1 - w) * _BLUE + w * _RED).round().astype(np.uint8)  # type: ignore[no-any-return]

    def key_colours(self) -> NDArray[np.uint8]:
        """The colours a frame must show exactly (intervention scale, walls, robots, arrows, text), (k, 3)
        uint8: a GIF writer keeps them in its palette."""
        fixed = np.array([_GREY[:3], _DOT[:3], _ARROW[:3], (0, 0, 0), (255, 255, 255)], dtype=np.uint8)
        return np.concatenate([self.ramp(8), fixed])

    def _colours(self, n: int, intervention: NDArray[np.float64] | None) -> list[tuple[int, ...]]:
        """Each robot's disc colour: blue to red with the filter's change of its input."""
        if intervention is None:
            return [tuple(_BLUE.astype(int))] * n
        w = np.clip(np.asarray(intervention, dtype=np.float64) / self.intervention_scale, 0.0, 1.0)[:, None]
        return [tuple(c) for c in ((1 - w) * _BLUE + w * _RED).round().astype(int).tolist()]

    def _draw_obstacles(self, draw: Any, to_px: Any, scale: float, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> None:
        """Walls as thick lines, discs as filled circles, any other obstacle as its solid (or thin)
        part of a grid over the view (its signed distance below half a grid cell)."""
        from swarm_env.obstacles import Circle, Segment, signed_distance

        grey = _GREY
        for obs in self.config.obstacles:
            if isinstance(obs, Segment):
                (x0, y0), (x1, y1) = to_px(np.array([obs.start, obs.end])).tolist()
                draw.line((x0, y0, x1, y1), fill=grey, width=max(int(0.06 * scale), 3 * _SUPERSAMPLE))
            elif isinstance(obs, Circle):
                (x, y), r = to_px(obs.center).tolist(), obs.radius * scale
                draw.ellipse((x - r, y - r, x + r, y + r), fill=grey)
            else:
                g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 96), np.linspace(lo[1], hi[1], 96)), axis=-1)
                d, _ = signed_distance(obs, g.reshape(1, -1, 2))
                cell = float(hi[0] - lo[0]) / 96
                h = cell * scale / 2
                for x, y in to_px(g.reshape(-1, 2)[d.reshape(-1) < cell / 2]).tolist():
                    draw.rectangle((x - h, y - h, x + h, y + h), fill=grey)

    def _draw_arrows(self, draw: Any, centres: NDArray[np.float64], u: NDArray[np.float64], scale: float) -> None:
        """One arrow per robot along its input, the longest 0.6 r_c long, with a head of a third of it."""
        norm = np.linalg.norm(u, axis=1)
        length = 0.6 * self.config.r_c * scale / max(float(norm.max()), 1e-12)
        tips = centres + length * u * np.array([1.0, -1.0])  # image y points down
        head = 0.2 * self.config.r_c * scale
        width = max(_SUPERSAMPLE, int(0.012 * scale))
        for (x0, y0), (x1, y1), n in zip(centres.tolist(), tips.tolist(), norm.tolist()):
            if n <= 0:
                continue
            draw.line((x0, y0, x1, y1), fill=_ARROW, width=width)
            shaft = float(np.hypot(x0 - x1, y0 - y1))
            back = np.array([x0 - x1, y0 - y1]) / max(shaft, 1e-12) * min(head, shaft / 2)
            for angle in (0.45, -0.45):
                c, s = np.cos(angle), np.sin(angle)
                bx, by = c * back[0] - s * back[1], s * back[0] + c * back[1]
                draw.line((x1, y1, x1 + bx, y1 + by), fill=_ARROW, width=width)

    def _draw_legend(self, draw: Any, px: int, scale: float) -> None:
        """A 1 m scale bar at the bottom right, the intervention colour ramp at the bottom left."""
        pad, h = 6 * _SUPERSAMPLE, self._title_px // 2
        y = px - pad - h
        draw.rectangle((px - pad - scale, y, px - pad, y + h // 2), fill=(0, 0, 0, 255))
        draw.text((px - pad - scale / 2, y - 2), "1 m", fill=(0, 0, 0), font=self._small, anchor="md")
        steps = 16
        width = px // 4
        for k, col in enumerate(map(tuple, self.ramp(steps).tolist())):
            draw.rectangle((pad + k * width / steps, y, pad + (k + 1) * width / steps, y + h), fill=(*col, 255))
        label = f"filter change 0 - {self.intervention_scale:g} N"
        draw.text((pad, y - 2), label, fill=(0, 0, 0), font=self._small, anchor="ld")

    def _show(self, frame: NDArray[np.uint8]) -> None:
        import matplotlib.pyplot as plt

        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots(figsize=(self.size / 80, self.size / 80), dpi=80)
            ax.set_axis_off()
            fig.subplots_adjust(0, 0, 1, 1)
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        self._window[0].canvas.draw_idle()
        plt.pause(1e-3)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
