"""Methods side by side at the same key budget: the ``bench`` command.

For every clip, every method keeps the same number of keys, so the error
columns compare like with like (the comparison of the paper's Figure 8). The
budget is either ``ratio * frames`` or, by default, whatever the first method
keeps with its own stopping rule (the seed method's choice when it is first).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mocapcompress.compression.budget import budget_count
from mocapcompress.compression.pipeline import select
from mocapcompress.errors import OptionError
from mocapcompress.metrics import measure
from mocapcompress.model import Clip, KeyframedClip

__all__ = ["BenchRow", "DEFAULT_METHODS", "bench_clip", "run_bench", "format_table", "summarize"]

DEFAULT_METHODS = ("saliency", "uniform", "curve-simplify", "decimate")


@dataclass(frozen=True)
class BenchRow:
    """One method on one clip. Errors are world joint position errors over all frames and joints."""

    clip: str
    method: str
    frames: int
    fps: float
    keys: int
    key_percent: float
    mean_error: float
    rms_error: float
    max_error: float
    mean_error_cm: float | None
    rms_error_cm: float | None
    max_error_cm: float | None
    mean_error_pct: float
    max_error_pct: float
    max_angle_error_deg: float
    worst_frame: int
    worst_joint: str
    seconds: float  # key selection only, not the measuring

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def bench_clip(
    clip: Clip | KeyframedClip,
    name: str,
    methods: Sequence[str] = DEFAULT_METHODS,
    ratio: float | None = None,
    unit: float | None = None,
    skip: int = 0,
) -> list[BenchRow]:
    """Run ``methods`` on one clip at one key budget.

    Parameters
    ----------
    clip : Clip or KeyframedClip
        A sparse clip is sampled to its dense timeline first.
    name : str
        Label for the rows.
    methods : sequence of str
        Compressor names; without ``ratio`` the first one sets the budget.
    ratio : float, optional
        Budget ``max(2, round(ratio * frames))`` for every method.
    unit : float, optional
        Metres per scene unit, for clips whose source does not say (for cm columns).
    skip : int
        Leave out the first ``skip`` frames (a T-pose lead-in, say).
    """
    if not methods:
        raise OptionError("bench needs at least one method")
    dense = clip.sample() if isinstance(clip, KeyframedClip) else clip
    if unit is not None:
        dense = dense.with_metadata(unit=float(unit))
    if skip:
        if not 0 <= skip < dense.num_frames:
            raise OptionError(f"{name}: cannot skip {skip} of its {dense.num_frames} frames")
        dense = Clip(dense.skeleton, dense.fps, dense.rotations[skip:], dense.translations[skip:],
                     None if dense.scales is None else dense.scales[skip:], dense.metadata)
    budget = None if ratio is None else budget_count(ratio, dense.num_frames)
    rows = []
    for method in methods:
        start = time.perf_counter()
        keys, used, params = select(dense, method) if budget is None else select(dense, method, num_keys=budget)
        seconds = time.perf_counter() - start
        kclip = dense.keyframed(keys, **{"compress:method": used, "compress:params": params})
        stats = measure(dense, kclip, method=used)
        if budget is None:
            budget = stats.num_keys
        rows.append(
            BenchRow(
                clip=name,
                method=method,
                frames=stats.num_frames,
                fps=dense.fps,
                keys=stats.num_keys,
                key_percent=stats.key_percent,
                mean_error=stats.mean_error,
                rms_error=stats.rms_error,
                max_error=stats.max_error,
                mean_error_cm=stats.mean_error_cm,
                rms_error_cm=stats.rms_error_cm,
                max_error_cm=stats.max_error_cm,
                mean_error_pct=stats.mean_error_pct,
                max_error_pct=stats.max_error_pct,
                max_angle_error_deg=stats.max_angle_error_deg,
                worst_frame=stats.worst_frame,
                worst_joint=stats.worst_joint,
                seconds=seconds,
            )
        )
    return rows


def run_bench(
    paths: Iterable[str | os.PathLike[str]],
    methods: Sequence[str] = DEFAULT_METHODS,
    ratio: float | None = None,
    unit: float | None = None,
    from_format: str | None = None,
    read_options: dict[str, Any] | None = None,
    skip: int = 0,
) -> list[BenchRow]:
    """:func:`bench_clip` on every file of ``paths``, read with :func:`mocapcompress.conversion.read`."""
    from mocapcompress import conversion

    rows: list[BenchRow] = []
    for path in paths:
        clip = conversion.read(path, from_format, **(read_options or {}))
        rows += bench_clip(clip, os.path.basename(os.fspath(path)), methods, ratio, unit, skip)
    return rows


def _cell(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def format_table(rows: Sequence[BenchRow]) -> str:
    """An aligned text table: one line per clip and method."""
    head = ("clip", "method", "frames", "keys", "keys%", "mean cm", "rms cm", "max cm",
            "mean %h", "max %h", "worst frame", "ms")
    body = [
        (
            r.clip, r.method, str(r.frames), str(r.keys), f"{r.key_percent:.2f}",
            _cell(r.mean_error_cm, ".3f"), _cell(r.rms_error_cm, ".3f"), _cell(r.max_error_cm, ".2f"),
            f"{r.mean_error_pct:.3f}", f"{r.max_error_pct:.2f}", f"{r.worst_frame} {r.worst_joint}",
            f"{1000 * r.seconds:.1f}",
        )
        for r in rows
    ]
    widths = [max(len(row[i]) for row in (head, *body)) for i in range(len(head))]
    left = {0, 1, 10}
    lines = []
    for row in (head, *body):
        cells = [c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)



def _mean_known(values: list[float | None]) -> float:
    """The mean of ``values``, all of them known (not None)."""
    return float(np.mean([float(v) for v in values if v is not None]))

def summarize(rows: Sequence[BenchRow]) -> list[dict[str, Any]]:
    """Per method: clips, mean of the clips' mean and max errors (% of body height, cm where all known),
    and on how many clips the method had the lowest mean and the lowest max error."""
    methods = list(dict.fromkeys(r.method for r in rows))
    clips = list(dict.fromkeys(r.clip for r in rows))
    table = {(r.clip, r.method): r for r in rows}
    out = []
    for m in methods:
        mine = [table[(c, m)] for c in clips if (c, m) in table]
        best_mean = sum(1 for c in clips if (c, m) in table and table[(c, m)].mean_error
                        <= min(table[(c, o)].mean_error for o in methods if (c, o) in table))
        best_max = sum(1 for c in clips if (c, m) in table and table[(c, m)].max_error
                       <= min(table[(c, o)].max_error for o in methods if (c, o) in table))
        cm_known = all(r.mean_error_cm is not None for r in mine)
        out.append({
            "method": m,
            "clips": len(mine),
            "mean_error_pct": float(np.mean([r.mean_error_pct for r in mine])),
            "max_error_pct": float(np.mean([r.max_error_pct for r in mine])),
            "mean_error_cm": _mean_known([r.mean_error_cm for r in mine]) if cm_known else None,
            "max_error_cm": _mean_known([r.max_error_cm for r in mine]) if cm_known else None,
            "best_mean": best_mean,
            "best_max": best_max,
            "seconds": float(np.sum([r.seconds for r in mine])),
        })
    return out
