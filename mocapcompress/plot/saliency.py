"""The saliency picture: one motion curve and what the method made of it.

Two panels on one time axis, as in Bulut & Capin's Figures 3, 4 and 7: the
curve (with its Gaussian average ``G(x, s)``) and, below, its saliency with
the mean threshold. Shaded spans are the candidate clusters (runs above the
mean); circles are the frame each cluster nominates; vertical lines are the
final keys of the whole clip (filled circles: nominations that became keys).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.plot._figure import frame_window, new_figure, save_figure
from mocapcompress.plot.data import SaliencyData, saliency_data

__all__ = ["draw_saliency", "plot_saliency"]

_CURVE, _SMOOTH, _SAL, _KEY, _RUN, _PICK = "#1f4e79", "#7fa7d1", "#b5531c", "#2d7d2d", "#f2c48d", "#b5531c"


def _unit_label(unit: str) -> str:
    return {"deg": "degrees", "cm": "cm", "units": "scene units"}[unit]


def _add_seconds_axis(ax: Any, fps: float) -> None:
    sec = ax.secondary_xaxis("top", functions=(lambda f: f / fps, lambda s: s * fps))
    sec.set_xlabel("time (s)")


def _fit_y(ax: Any, *curves: NDArray[np.float64], bottom: float | None = None) -> None:
    """Y limits that fit the visible part of ``curves`` with a small margin."""
    lo = min(float(c.min()) for c in curves) if bottom is None else bottom
    hi = max(float(c.max()) for c in curves)
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    ax.set_ylim(lo - (pad if bottom is None else 0.0), hi + pad)


def draw_saliency(
    fig: Any, data: SaliencyData, title: str | None = None, window: tuple[int, int] | None = None
) -> tuple[Any, Any]:
    """Draw ``data`` on ``fig`` (a Figure or SubFigure) as two stacked axes; returns them.

    ``window`` (first, last frame, inclusive) zooms the time axis; the legend
    counts stay those of the whole clip.
    """
    from matplotlib.ticker import MaxNLocator

    a, b = frame_window(window, data.curve.size)
    ax_curve, ax_sal = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    frames = data.frames
    clustered = np.zeros(frames.size, bool)
    for first, last in data.runs:  # loop over clusters, not frames
        clustered[first : last + 1] = True
    for ax in (ax_curve, ax_sal):
        ax.fill_between(frames, 0, 1, where=clustered, step="mid", transform=ax.get_xaxis_transform(),
                        color=_RUN, alpha=0.45, lw=0)
        ax.vlines(data.keys, 0, 1, transform=ax.get_xaxis_transform(), color=_KEY, lw=0.8, alpha=0.8, zorder=1)
        ax.grid(True, axis="y", lw=0.4, alpha=0.5)
    unit = _unit_label(data.unit)
    ax_curve.plot(frames, data.smooth, color=_SMOOTH, lw=1.0, label=f"G(x, σ), σ = {data.sigma_frames:.3g} frames")
    ax_curve.plot(frames, data.curve, color=_CURVE, lw=1.4, label="motion curve")
    kept = np.isin(data.picks, data.keys)
    ax_curve.plot(data.picks[~kept], data.curve[data.picks[~kept]], "o", mfc="none", mec=_PICK, ms=6,
                  label="cluster pick (dropped)")
    ax_curve.plot(data.picks[kept], data.curve[data.picks[kept]], "o", color=_PICK, ms=6, label="cluster pick (key)")
    ax_curve.set_ylabel(f"{data.channel} ({unit})")
    ax_curve.plot([], [], color=_KEY, lw=0.8, label=f"final keys ({data.keys.size})")
    ax_curve.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)

    ax_sal.plot(frames, data.saliency, color=_SAL, lw=1.2, label="saliency |G(x, σ) − G(x, 2σ)|")
    ax_sal.axhline(data.threshold, color="k", ls="--", lw=1.0, label=f"mean threshold {data.threshold:.3g}")
    ax_sal.plot(data.picks, data.saliency[data.picks], "o", mfc="none", mec=_PICK, ms=5)
    ax_sal.fill_between([], [], color=_RUN, alpha=0.45, label=f"candidate clusters ({len(data.runs)})")
    ax_sal.set_ylabel(f"saliency ({unit})")
    ax_sal.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_sal.set_xlabel("frame")
    ax_sal.set_xlim(a - 0.5, b + 0.5)
    shown = slice(a, b + 1)
    _fit_y(ax_curve, data.curve[shown], data.smooth[shown])
    _fit_y(ax_sal, data.saliency[shown], np.array([data.threshold]), bottom=0.0)
    ax_sal.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    _add_seconds_axis(ax_curve, data.fps)
    span = "" if (a, b) == (0, frames.size - 1) else f", frames {a}-{b}"
    ax_curve.set_title(title or f"{data.label}: curve saliency{span}", fontsize="medium")
    return ax_curve, ax_sal


def plot_saliency(
    clip: Clip | KeyframedClip,
    path: str | os.PathLike[str],
    joint: str,
    channel: str | None = None,
    *,
    keys: Any = None,
    window: tuple[int, int] | None = None,
    width: int = 1200,
    height: int = 700,
    dpi: float = 100,
    **options: Any,
) -> tuple[Path, SaliencyData]:
    """Write the saliency picture of one curve of ``joint`` to ``path`` (.png, .svg, .pdf).

    ``options`` are the saliency options (``sigma``, ``min_gap``, ...);
    ``keys`` overrides the final keys shown; ``window`` (first, last frame)
    zooms the time axis. Returns the path and the data drawn.
    """
    data = saliency_data(clip, joint, channel, keys=keys, **options)
    fig = new_figure(width, height, dpi)
    draw_saliency(fig, data, window=window)
    return save_figure(fig, path), data
