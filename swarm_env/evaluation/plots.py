"""Torn frequencies on a sweep's panels.

A frequency where most of a controller's trials tore has no mean to draw (the torn-trial rule of
:class:`~swarm_env.evaluation.SweepResult`), and a controller torn at every frequency has no curve at
all: left to the curves alone it would vanish from the figure and its legend. These helpers draw
such a frequency as an x at the foot of the panel, in the controller's colour, and label the
controller with its torn count.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["TORN_NOTE", "mark_torn", "torn_label"]

#: The figure's note explaining the markers :func:`mark_torn` draws.
TORN_NOTE = "x at a panel's foot: a frequency where most of that controller's trials tore"


def torn_label(name: str, torn: int, runs: int) -> str:
    """``name`` as a legend entry of a controller ``torn`` of whose ``runs`` runs tore."""
    return f"{name} (torn: {torn}/{runs} runs)"


def mark_torn(ax: Any, omegas: Sequence[float], style: dict[str, Any], slot: int = 0, label: str | None = None) -> None:
    """An x per omega of ``omegas`` at the foot of ``ax`` in the colour of ``style``.

    x is in data coordinates, y in axes fraction: the markers sit at the same height on log and
    linear axes and leave the y limits to the curves. ``slot`` stacks the markers of controllers
    torn at the same omega one above the other. ``label`` None keeps them out of the legend (the
    controller's curve carries its entry).
    """
    from matplotlib.transforms import blended_transform_factory

    ax.set_xscale("log")  # as the curves (FrequencyResponse.plot): a controller torn throughout draws no curve
    ax.plot(
        np.asarray(omegas, dtype=float),
        np.full(len(omegas), 0.04 + 0.035 * slot),
        transform=blended_transform_factory(ax.transData, ax.transAxes),
        linestyle="none",
        marker="x",
        markersize=6,
        markeredgewidth=1.5,
        color=style["color"],
        zorder=style.get("zorder", 3),
        clip_on=False,
        label="_nolegend_" if label is None else label,
    )
