"""Progress of one long command (``convert``) on stderr: a bar on a terminal, plain lines otherwise.

The conversion does not report its stages, so this shows that it is alive
and for how long: nothing for the first second (a quick conversion stays
silent), then on a terminal an indeterminate bar redrawn in place, in the
style of :class:`mocapcompress.batching.progress.TerminalProgress`
(``[###-----]``, the line cleared with ``\\r\\x1b[K``), and elsewhere (a log,
a pipe) one line when it starts to take long and one when it is done.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
from types import TracebackType
from typing import TextIO

__all__ = ["Elapsed", "DELAY"]

#: Seconds a command runs before any progress shows.
DELAY = 1.0
#: Seconds between redraws of the bar.
INTERVAL = 0.1
#: Seconds between the plain "still" lines when not on a terminal.
LOG_EVERY = 30.0

_BAR = 20
_BLOCK = 5


def _isatty(stream: TextIO) -> bool:
    # The same test as batching.progress.make_progress: a terminal that is not TERM=dumb.
    try:
        return bool(stream.isatty()) and os.environ.get("TERM") != "dumb"
    except (AttributeError, ValueError):
        return False


def _is_os_stream(stream: TextIO) -> bool:
    """Whether ``stream`` is backed by a file descriptor (a terminal, a pipe, a log file).

    Progress is for a person or a log watching the process; an in-memory
    stream (a program embedding :func:`~mocapcompress.cli.main` to capture its
    messages, the tests) gets the messages only, the same at any speed.
    """
    try:
        stream.fileno()
    except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation is an OSError
        return False
    return True


class Elapsed:
    """A context manager showing ``label`` and the elapsed time on ``stream`` while its block runs.

    Parameters
    ----------
    stream : text stream
        Where the progress goes (stderr).
    label : str
        What is being done, e.g. ``"converting walk.bvh -> walk.glb"``.
    quiet : bool
        Show nothing (``-q``). Also the default for a stream without a file
        descriptor (``io.StringIO``) unless ``bar`` is given.
    bar : bool, optional
        A redrawn bar (default: when ``stream`` is a terminal) instead of plain lines.
    """

    def __init__(self, stream: TextIO, label: str, *, quiet: bool = False, bar: bool | None = None) -> None:
        self.stream = stream
        self.label = label
        self.quiet = quiet or not (_is_os_stream(stream) or bar is not None)
        self.bar = _isatty(stream) if bar is None else bar
        self.t0 = 0.0
        self.shown = False  # whether anything was written (so the end is written too)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_log = 0.0

    def __enter__(self) -> Elapsed:
        self.t0 = time.monotonic()
        if not self.quiet:
            # A daemon thread: an interrupted command never waits for it.
            self._thread = threading.Thread(target=self._run, name="mocapcompress-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if not self.shown:
            return
        if self.bar:
            self._write("\r\x1b[K")  # the bar goes; an error or the stats print on a clean line
        elif kind is None:
            self._write(f"mocapcompress: {self._done_label()} in {time.monotonic() - self.t0:.1f} s\n")

    def _done_label(self) -> str:
        head, _, rest = self.label.partition(" ")
        return (head[:-3] + "ed" if head.endswith("ing") else head) + (" " + rest if rest else "")

    def _run(self) -> None:
        if self._stop.wait(DELAY):
            return
        while True:
            self._show(time.monotonic() - self.t0)
            if self._stop.wait(INTERVAL if self.bar else 1.0):
                return

    def _show(self, elapsed: float) -> None:
        if self.bar:
            width = shutil.get_terminal_size((80, 24)).columns
            # An indeterminate bar: a block sweeping back and forth, one cell per redraw.
            span = _BAR - _BLOCK
            step = int(elapsed / INTERVAL) % (2 * span)
            at = step if step <= span else 2 * span - step
            cells = "-" * at + "#" * _BLOCK + "-" * (span - at)
            self._write(f"\r\x1b[K[{cells}] {self.label}  {elapsed:.1f} s"[: width])
        elif not self.shown:
            self._write(f"mocapcompress: {self.label} ...\n")
            self._last_log = elapsed
        elif elapsed - self._last_log >= LOG_EVERY:
            self._write(f"mocapcompress: still {self.label} ({elapsed:.0f} s)\n")
            self._last_log = elapsed
        self.shown = True

    def _write(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed or broken stderr must not fail the conversion
            pass
