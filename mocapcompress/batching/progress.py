"""Showing a batch: a progress bar on a terminal, plain log lines otherwise, a summary at the end.

Both reporters implement the protocol :func:`mocapcompress.batching.run.batch`
calls: ``start(total)``, ``started(job)`` (when a job starts in-process or
is handed to a pool process; Dask runs do not report starts), ``finished(result, done, total)``
and ``close(results)``.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from mocapcompress.batching.jobs import BatchResult, Job

__all__ = ["TerminalProgress", "LogProgress", "make_progress", "summarize", "format_summary", "write_report"]


def failure_line(result: BatchResult) -> str:
    """``src: reason``, without the path twice when the reason already starts with it."""
    error = result.error or ""
    return error if error.startswith(result.src) else f"{result.src}: {error}"


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class _Base:
    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.total = 0
        self.t0 = time.monotonic()
        self.current = ""
        self.ran = 0  # jobs actually run (not skipped), for the rate

    def start(self, total: int) -> None:
        self.total, self.t0 = total, time.monotonic()

    def started(self, job: Job) -> None:
        self.current = Path(job.src).name

    def _rate(self) -> float:
        elapsed = time.monotonic() - self.t0
        return self.ran / elapsed if elapsed > 0 else 0.0

    def close(self, results: list[BatchResult]) -> None:
        print(format_summary(results, time.monotonic() - self.t0), file=self.stream)


class TerminalProgress(_Base):
    """One redrawn line: ``[####----]  12/40  02_01.bvh  1.8 files/s  ETA 0:15``."""

    def __init__(self, stream: TextIO, min_interval: float = 0.1) -> None:
        super().__init__(stream)
        self.min_interval = min_interval
        self._last_draw = 0.0
        self._done = 0
        self._started = False

    def started(self, job: Job) -> None:
        super().started(job)
        self._started = True
        self._draw(force=True)

    def finished(self, result: BatchResult, done: int, total: int) -> None:
        self._done, self.total = done, total
        self.ran += result.status != "skipped"
        if not self._started:  # Dask: no start events, show the latest file instead
            self.current = Path(result.src).name
        if result.status == "failed":
            # Failures scroll above the bar, so none is lost when the bar is redrawn.
            self._clear()
            print(f"FAILED {failure_line(result)}", file=self.stream)
        self._draw(force=result.status == "failed" or done == total)

    def _clear(self) -> None:
        self.stream.write("\r\x1b[K")

    def _draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_draw < self.min_interval:
            return
        self._last_draw = now
        width = shutil.get_terminal_size((80, 24)).columns
        rate = self._rate()
        left = self.total - self._done
        eta = f"ETA {_clock(left / rate)}" if rate > 0 and left else "ETA --:--" if left else "done"
        bar_w = 20
        filled = int(bar_w * self._done / self.total) if self.total else bar_w
        head = f"[{'#' * filled}{'-' * (bar_w - filled)}] {self._done}/{self.total}"
        tail = f"{rate:.2f} files/s  {eta}"
        room = max(0, width - len(head) - len(tail) - 5)
        name = self.current if len(self.current) <= room else "…" + self.current[-(room - 1):] if room > 1 else ""
        self._clear()
        self.stream.write(f"{head}  {name:<{room}}  {tail}"[: width - 1])
        self.stream.flush()

    def close(self, results: list[BatchResult]) -> None:
        self._clear()  # the summary replaces the bar
        super().close(results)


class LogProgress(_Base):
    """One line per finished file, for logs and pipes."""

    def finished(self, result: BatchResult, done: int, total: int) -> None:
        self.ran += result.status != "skipped"
        width = len(str(total))
        head = f"[{done:>{width}}/{total}] {result.status:<7} "
        if result.status == "failed":
            print(head + failure_line(result), file=self.stream, flush=True)
            return
        head += result.src
        if result.status == "ok":
            detail = f" -> {result.dst}"
            if result.keys is not None:
                guessed = " (unit guessed)" if result.unit_source == "guess" else ""
                dropped = ", rest pose dropped" if result.rest_pose_dropped else ""
                detail += (f" ({result.keys}/{result.frames} keys, max error {result.max_error:.3g} "
                           f"{result.error_unit}{guessed}{dropped})")
            detail += f" {result.seconds:.2f}s"
        else:
            detail = f": {result.error}"
        print(head + detail, file=self.stream, flush=True)


def make_progress(stream: TextIO, mode: str = "auto") -> TerminalProgress | LogProgress | None:
    """``auto``: a bar when ``stream`` is a terminal, else log lines; ``bar``, ``log`` or ``none``."""
    if mode == "none":
        return None
    if mode == "bar" or (mode == "auto" and _isatty(stream)):
        return TerminalProgress(stream)
    return LogProgress(stream)


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty()) and os.environ.get("TERM") != "dumb"
    except (AttributeError, ValueError):
        return False


def summarize(results: list[BatchResult]) -> dict[str, Any]:
    """Totals over a batch: counts, frames in, keys out, mean key ratio, errors, failures.

    Errors are means over clips of each clip's own mean (and the largest max),
    in cm over the clips whose unit is known and in scene units over the others.
    """
    measured = [r for r in results if r.status in ("ok", "skipped") and r.keys is not None]
    # (frames, keys) and (mean, max, src) of the measured results: run_job sets them all together.
    counts = [(r.frames, r.keys) for r in measured if r.frames is not None and r.keys is not None]
    summary: dict[str, Any] = {
        "files": len(results),
        "ok": sum(r.status == "ok" for r in results),
        "skipped": sum(r.status == "skipped" for r in results),
        "failed": sum(r.status == "failed" for r in results),
        "frames_in": sum(frames for frames, _ in counts),
        "keys_out": sum(keys for _, keys in counts),
        "mean_ratio": statistics.fmean(keys / frames for frames, keys in counts) if counts else None,
        "failures": [{"src": r.src, "error": r.error, "line": failure_line(r)}
                     for r in results if r.status == "failed"],
    }
    for unit in ("cm", "units"):
        mine = [r for r in measured if r.error_unit == unit and r.mean_error is not None and r.max_error is not None]
        group = [(r.mean_error, r.max_error, r.src) for r in mine if r.mean_error is not None
                 and r.max_error is not None]  # repeated for mypy, which does not narrow through the first
        if group:
            worst = max(group, key=lambda g: g[1])
            summary[f"error_{unit}"] = {
                "clips": len(group),
                "mean": statistics.fmean(mean for mean, _, _ in group),
                "max": worst[1],
                "max_src": worst[2],
                "unit_guessed": sum(r.unit_source == "guess" for r in mine),
            }
    return summary


def format_summary(results: list[BatchResult], wall: float | None = None) -> str:
    """The summary as an aligned table, failures listed with their one-line reasons."""
    s = summarize(results)
    rows = [("files", f"{s['files']} ({s['ok']} converted, {s['skipped']} skipped, {s['failed']} failed)")]
    rows.append(("frames in", str(s["frames_in"])))
    rows.append(("keys out", str(s["keys_out"])))
    if s["mean_ratio"] is not None:
        rows.append(("mean ratio", f"{100 * s['mean_ratio']:.2f}% of frames kept"))
    for unit in ("cm", "units"):
        e = s.get(f"error_{unit}")
        if e:
            note = f" over {e['clips']} clips" if unit == "units" or "error_units" in s else ""
            if e.get("unit_guessed"):
                note += f" (unit guessed for {e['unit_guessed']} of {e['clips']} clips)"
            rows.append(("mean error", f"{e['mean']:.3g} {unit}{note}"))
            rows.append(("max error", f"{e['max']:.3g} {unit} ({Path(e['max_src']).name})"))
    if wall is not None:
        rows.append(("wall time", f"{wall:.2f} s"))
    width = max(len(k) for k, _ in rows)
    lines = [f"{k:<{width}}  {v}" for k, v in rows]
    if s["failures"]:
        lines.append("failures")
        lines += [f"  {f['line']}" for f in s["failures"]]
    return "\n".join(lines)


def write_report(path: str | os.PathLike[str], results: list[BatchResult]) -> None:
    """Every result and the summary as JSON, written atomically."""
    path = Path(path)
    doc = {"summary": summarize(results), "results": [r.as_dict() for r in results]}
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)
