"""The contact sheet: key poses as stick figures, front and side, frame number under each.

Every pose is drawn at the same scale (one body size for the whole sheet) and
centred on its root, so postures compare across cells; the grey line is the
lowest joint height over the shown poses (the floor, for a clip that has one).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from mocapcompress.model import KeyframedClip
from mocapcompress.plot._figure import new_figure, save_figure
from mocapcompress.plot.data import PosesData, poses_data

__all__ = ["draw_poses", "plot_poses", "grid_shape"]

_BONE, _JOINT, _FLOOR = "#1f4e79", "#b5531c", "#9a9a9a"


def grid_shape(count: int, width: int, height: int, cell_aspect: float = 1.0) -> tuple[int, int]:
    """Rows and columns for ``count`` cells of ``cell_aspect`` (w/h) filling a width x height sheet."""
    cols = max(1, min(count, round(math.sqrt(count * (width / height) / cell_aspect))))
    return math.ceil(count / cols), cols


def _view(ax: Any, pts: Any, parents: Any, axes: tuple[int, int], centre: float, half: float,
          floor: float, top: float) -> None:
    from matplotlib.collections import LineCollection

    h, v = axes
    child = np.flatnonzero(parents >= 0)
    segs = np.stack([pts[parents[child]][:, [h, v]], pts[child][:, [h, v]]], axis=1)
    ax.add_collection(LineCollection(list(segs), colors=_BONE, linewidths=1.6, capstyle="round"))
    ax.plot(pts[:, h], pts[:, v], "o", color=_JOINT, ms=1.8)
    ax.axhline(floor, color=_FLOOR, lw=0.8)
    ax.set_xlim(centre - half, centre + half)
    ax.set_ylim(floor - 0.05 * (top - floor), top)
    ax.set_aspect("equal", adjustable="box")
    ax.set_anchor("S")  # sit on the frame label when the cell is taller than the figure
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def draw_poses(fig: Any, data: PosesData, width: int, height: int) -> list[Any]:
    """Draw the sheet on ``fig``; returns the subfigure of each pose."""
    P = data.frames.size
    rows, cols = grid_shape(P, width, height)
    cells = fig.subfigures(rows, cols, squeeze=False)
    pos = data.positions  # (P, J, 3)
    up = data.up
    floor, top = float(pos[..., up].min()), float(pos[..., up].max())
    span = top - floor
    horizontal = [a for a in (0, 1, 2) if a != up]
    # One half-width for every view and pose: the largest horizontal reach from a pose's root.
    reach = np.abs(pos[..., horizontal] - pos[:, :1, horizontal]).max() if pos.shape[1] > 1 else 0.0
    half = 1.1 * max(float(reach), 0.25 * span, 1e-9)
    top = top + 0.08 * max(span, half)
    used = []
    for i, frame in enumerate(data.frames):
        cell = cells[i // cols, i % cols]
        front, side = cell.subplots(1, 2)
        pts = pos[i]
        _view(front, pts, data.parents, data.front, float(pts[0, data.front[0]]), half, floor, top)
        _view(side, pts, data.parents, data.side, float(pts[0, data.side[0]]), half, floor, top)
        if i < cols:
            front.set_title("front", fontsize="small", color="#555555")
            side.set_title("side", fontsize="small", color="#555555")
        cell.supxlabel(f"frame {int(frame)}  ({frame / data.fps:.2f} s)", fontsize="small")
        used.append(cell)
    shown = f"{P} of {data.keys.size} keys" if P < data.keys.size else f"{P} keys"
    fig.suptitle(f"key poses ({shown})", fontsize="medium")
    return used


def plot_poses(
    kclip: KeyframedClip,
    path: str | os.PathLike[str],
    *,
    limit: int = 12,
    up_axis: str | None = None,
    width: int = 1200,
    height: int = 800,
    dpi: float = 100,
) -> tuple[Path, PosesData]:
    """Write the contact sheet of ``kclip``'s key poses (at most ``limit``) to ``path``."""
    data = poses_data(kclip, limit=limit, up_axis=up_axis)
    fig = new_figure(width, height, dpi)
    draw_poses(fig, data, width, height)
    return save_figure(fig, path), data
