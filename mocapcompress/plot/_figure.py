"""The one place matplotlib is imported: figures of an exact pixel size, saved by extension.

Figures are :class:`matplotlib.figure.Figure` objects made directly (no
``pyplot``), so nothing global is shared between figures or with a caller's
own pyplot session; the file format follows the extension (PNG, SVG, PDF).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Literal

from mocapcompress.atomic import OutputStage
from mocapcompress.errors import MissingDependencyError, MocapError, OptionError

__all__ = ["require_matplotlib", "new_figure", "save_figure", "check_size", "frame_window", "FORMATS"]

#: Extensions the plots write, and what they are.
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


def require_matplotlib() -> Any:
    """Import matplotlib (Agg rendering) or raise :class:`MissingDependencyError`."""
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError:
        raise MissingDependencyError("matplotlib", "plot", "Plotting") from None
    return matplotlib


def check_size(width: int, height: int, dpi: float) -> None:
    """Reject sizes that cannot make a readable picture."""
    if not (isinstance(width, int) and isinstance(height, int)) or width < 100 or height < 100:
        raise OptionError(f"picture size must be at least 100x100 pixels, got {width}x{height}")
    if width > 20000 or height > 20000:
        raise OptionError(f"picture size {width}x{height} is over 20000 pixels on a side")
    if not 10 <= dpi <= 1200:
        raise OptionError(f"dpi must be within 10..1200, got {dpi}")


def new_figure(width: int, height: int, dpi: float,
               layout: Literal["constrained", "compressed", "tight"] | None = "constrained") -> Any:
    """A figure of ``width`` x ``height`` pixels at ``dpi`` (for SVG: that size in points x 72 / dpi)."""
    require_matplotlib()
    from matplotlib.figure import Figure

    check_size(width, height, dpi)
    return Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout=layout)


def output_format(path: str | os.PathLike[str]) -> str:
    """The format for ``path``'s extension (OptionError for others)."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise OptionError(f"{path}: pictures are written as {', '.join(FORMATS)}; got {ext or 'no extension'!r}")
    return FORMATS[ext]


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` to ``path`` atomically in the format of its extension; returns the path.

    No ``bbox_inches="tight"``: that would change the asked pixel size.
    """
    fmt = output_format(path)
    path = Path(path)
    # No date in SVG/PDF metadata, so the same command writes the same bytes.
    metadata = {"Date": None} if fmt in ("svg", "pdf") else None
    import matplotlib

    try:
        # A fixed salt makes the SVG element ids repeatable too (restored on exit).
        with matplotlib.rc_context({"svg.hashsalt": "mocapcompress"}), OutputStage() as stage:
            fig.savefig(stage(path), format=fmt, dpi=fig.dpi, metadata=metadata)
    except OSError as exc:
        raise MocapError(f"{path}: {exc.strerror or exc}") from exc
    return path


def to_bytes(fig: Any, fmt: str = "png") -> bytes:
    """``fig`` rendered in memory (for reports that embed it)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=fig.dpi)
    return buf.getvalue()


def frame_window(window: tuple[int, int] | None, num_frames: int) -> tuple[int, int]:
    """The inclusive frame range to show, checked against the clip."""
    if window is None:
        return 0, num_frames - 1
    a, b = int(window[0]), int(window[1])
    if not 0 <= a < b <= num_frames - 1:
        raise OptionError(f"frame range {a}:{b} must satisfy 0 <= start < end <= {num_frames - 1}")
    return a, b
