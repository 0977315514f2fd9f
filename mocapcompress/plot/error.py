"""The error picture: world joint error over time, one line per method, keys marked.

Each line is the largest world-space joint error at every original frame
(end sites included), the quantity ``CompressionStats.max_error`` is the
maximum of; the markers on a line are that method's keys (where its error
is zero) and a rug along the top repeats them so close keys stay readable.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.plot._figure import frame_window, new_figure, save_figure
from mocapcompress.plot.data import ErrorData, error_data

__all__ = ["draw_error", "plot_error", "UNIT_LABELS"]

UNIT_LABELS = {"cm": "cm", "%": "% of body height", "units": "scene units"}
_COLOURS = ("#1f4e79", "#b5531c", "#2d7d2d", "#7b3f99", "#8c6d1f", "#3b8b8b")


def draw_error(ax: Any, data: ErrorData, title: str | None = None, window: tuple[int, int] | None = None) -> None:
    """Draw ``data`` on one axes; ``window`` (first, last frame) zooms the time axis."""
    from matplotlib.ticker import MaxNLocator

    a, b = frame_window(window, data.num_frames)
    unit = UNIT_LABELS[data.unit]
    suffix = "%" if data.unit == "%" else f" {data.unit}"
    frames = np.arange(data.num_frames)
    n = len(data.methods)
    for i, m in enumerate(data.methods):
        colour = _COLOURS[i % len(_COLOURS)]
        label = (f"{m.method}: {m.keys.size} keys, mean {m.max_error.mean():.3g}{suffix}, "
                 f"max {m.max_error.max():.3g}{suffix}")
        ax.plot(frames, m.max_error, color=colour, lw=1.2, label=label)
        ax.plot(m.keys, m.max_error[m.keys], "o", color=colour, ms=3.5)
        # Rug of keys, one row per method, in axes coordinates along the top.
        y = 1.0 - 0.035 * (i + 1)
        rug = m.keys[(m.keys >= a) & (m.keys <= b)]  # unclipped, so only the visible ones
        ax.plot(rug, np.full(rug.size, y), "|", color=colour, ms=7, mew=1.2,
                transform=ax.get_xaxis_transform(), clip_on=False)
    top = max(float(m.max_error[a : b + 1].max()) for m in data.methods)
    # Rounding noise of a lossless result (1e-14) is no scale for an axis.
    ax.set_ylim(0, (top if top > 1e-9 else 1.0) * (1.12 + 0.05 * n))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlim(a - 0.5, b + 0.5)
    ax.set_xlabel("frame")
    ax.set_ylabel(f"max world joint error ({unit})")
    sec = ax.secondary_xaxis("top", functions=(lambda f: f / data.fps, lambda s: s * data.fps))
    sec.set_xlabel("time (s)")
    ax.grid(True, lw=0.4, alpha=0.5)
    fig = ax.get_figure(root=True)
    cols = 2 if fig.get_figwidth() * fig.dpi >= 900 else 1  # two columns of labels need the room
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=min(n, cols), fontsize="small", frameon=False)
    ax.set_title(title or f"reconstruction error at {data.num_keys} keys "
                 f"({100 * data.num_keys / data.num_frames:.1f}% of {data.num_frames} frames)", fontsize="medium")


def plot_error(
    clip: Clip | KeyframedClip,
    path: str | os.PathLike[str],
    methods: Sequence[str],
    *,
    ratio: float | None = None,
    num_keys: int | None = None,
    unit: str | None = None,
    options: dict[str, dict[str, Any]] | None = None,
    window: tuple[int, int] | None = None,
    width: int = 1200,
    height: int = 600,
    dpi: float = 100,
) -> tuple[Path, ErrorData]:
    """Compress ``clip`` with each method at one budget and write the error picture to ``path``."""
    data = error_data(clip, methods, ratio=ratio, num_keys=num_keys, unit=unit, options=options)
    fig = new_figure(width, height, dpi)
    draw_error(fig.subplots(), data, window=window)
    return save_figure(fig, path), data
