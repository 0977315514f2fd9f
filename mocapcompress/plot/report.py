"""The picture report of one conversion: saliency and error plots, as an image or an HTML page.

``convert --report out.png`` (or ``.svg``/``.pdf``) writes one image with the
saliency of the most telling joint on top and the reconstruction error with
the keys below; ``--report out.html`` writes a self-contained page with both
pictures embedded as PNG (``data:`` URIs) and the compression stats as a
table.
"""

from __future__ import annotations

import base64
import html
import os
from pathlib import Path

from mocapcompress.atomic import OutputStage
from mocapcompress.compression.methods.saliency import DEFAULTS
from mocapcompress.errors import MocapError
from mocapcompress.metrics import CompressionStats, stats_rows
from mocapcompress.model import Clip, KeyframedClip
from mocapcompress.plot._figure import new_figure, output_format, save_figure, to_bytes
from mocapcompress.plot.data import (
    ErrorData,
    SaliencyData,
    error_unit,
    method_error,
    most_informative_joint,
    saliency_data,
)
from mocapcompress.plot.error import draw_error
from mocapcompress.plot.saliency import draw_saliency

__all__ = ["write_report", "report_data"]


def report_data(
    clip: Clip | KeyframedClip,
    kclip: KeyframedClip,
    stats: CompressionStats,
    joint: str | None = None,
    unit: str | None = None,
) -> tuple[SaliencyData, ErrorData]:
    """What the report draws: the saliency of ``joint`` with ``kclip``'s keys, and ``kclip``'s error.

    The saliency uses the conversion's own saliency parameters when its method
    was ``saliency`` (from ``metadata["compress:params"]``), else the defaults;
    ``joint`` defaults to :func:`~mocapcompress.plot.data.most_informative_joint`.
    """
    clip = clip.sample() if isinstance(clip, KeyframedClip) else clip
    params = kclip.metadata.get("compress:params") or {}
    opts = {k: params[k] for k in DEFAULTS if k in params} if stats.method == "saliency" else {}
    joint = joint or most_informative_joint(clip, kclip.keys, **opts)
    sal = saliency_data(clip, joint, keys=kclip.keys, **opts)
    name, factor = error_unit(clip, unit)
    err = method_error(clip, kclip, stats, factor)
    return sal, ErrorData((err,), kclip.num_keys, clip.num_frames, float(clip.fps), name)


def _html_page(title: str, images: list[tuple[str, bytes]], stats: CompressionStats, width: int) -> str:
    rows = "\n".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in stats_rows(stats))
    figs = "\n".join(
        f'<figure><img alt="{html.escape(alt)}" width="{width}" '
        f'src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}"><figcaption>{html.escape(alt)}'
        f"</figcaption></figure>"
        for alt, png in images
    )
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; margin-bottom: 1.5em; }}
th, td {{ text-align: left; padding: 0.2em 0.8em; border-bottom: 1px solid #ddd; }}
img {{ max-width: 100%; height: auto; }}
figcaption {{ color: #555; font-size: 0.9em; }}
</style>
</head>
<body>
<h1>{html.escape(title)}</h1>
<table>
{rows}
</table>
{figs}
</body>
</html>
"""


def check_report_path(path: str | os.PathLike[str]) -> None:
    """Raise before any work if ``path`` has an extension the report cannot be written as."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        output_format(path)


def write_report(
    path: str | os.PathLike[str],
    clip: Clip | KeyframedClip,
    kclip: KeyframedClip,
    stats: CompressionStats,
    *,
    width: int = 1200,
    height: int | None = None,
    dpi: float = 100,
    joint: str | None = None,
    title: str | None = None,
) -> Path:
    """Write the report of one conversion to ``path`` (.png, .svg, .pdf or .html).

    Parameters
    ----------
    path : path
        The extension picks the form: an image with both plots stacked, or an
        HTML page with each plot embedded.
    clip : Clip or KeyframedClip
        The source (a sparse source is sampled on its timeline).
    kclip : KeyframedClip
        What the conversion wrote (on the source's timeline).
    stats : CompressionStats
    width, height : int
        Pixels of the image (HTML: of each embedded picture); the default
        height is 1100 for the stacked image, 650 per HTML picture.
    dpi : float
    joint : str, optional
        Joint whose saliency is shown (default: the one that nominates most keys).
    title : str, optional
        Heading (default: the method and key count).

    Returns
    -------
    Path
        Written atomically: a failure leaves nothing behind.
    """
    path = Path(path)
    check_report_path(path)  # reject other extensions before any work
    is_html = path.suffix.lower() in (".html", ".htm")
    sal, err = report_data(clip, kclip, stats, joint)
    title = title or (f"{stats.method}: {stats.num_keys} keys of {stats.num_frames} frames "
                      f"({stats.key_percent:.1f}%)")
    if not is_html:
        fig = new_figure(width, height or 1100, dpi)
        top, bottom = fig.subfigures(2, 1, height_ratios=(3, 2))
        draw_saliency(top, sal)
        draw_error(bottom.subplots(), err)
        fig.suptitle(title)
        return save_figure(fig, path)
    h = height or 650
    fig = new_figure(width, h, dpi)
    draw_saliency(fig, sal)
    images = [(f"saliency of {sal.label} with the final keys", to_bytes(fig))]
    fig = new_figure(width, h, dpi)
    draw_error(fig.subplots(), err)
    images.append(("world joint error over time, keys marked", to_bytes(fig)))
    page = _html_page(title, images, stats, width)
    try:
        with OutputStage() as stage:
            stage(path).write_text(page, encoding="utf-8")
    except OSError as exc:
        raise MocapError(f"{path}: {exc.strerror or exc}") from exc
    return path
