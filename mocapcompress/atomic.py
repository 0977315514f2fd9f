"""All-or-nothing output: stage files next to their targets, then commit them together."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import TracebackType

__all__ = ["OutputStage"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class OutputStage:
    """A set of output files written to temporary paths and moved into place together.

    Use as a context manager; calling the stage with a final path returns the
    temporary path to write to::

        with OutputStage() as stage:
            stage(target).write_bytes(data)
        # target now holds data; on an exception nothing was created or replaced

    The temporary file lives in the target's folder, so the final
    :func:`os.replace` is an atomic rename on the same file system.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}

    def __call__(self, final: str | os.PathLike[str]) -> Path:
        target = Path(final).absolute()
        if target in self._staged:
            return self._staged[target]
        # Keep the real suffix last: some libraries (pxr) pick the format by extension.
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".part{target.suffix}", dir=target.parent)
        os.close(fd)
        self._staged[target] = Path(tmp)
        return Path(tmp)

    @property
    def targets(self) -> list[Path]:
        """The final paths staged so far."""
        return list(self._staged)

    def commit(self) -> None:
        """Move every staged file into place."""
        mode = 0o666 & ~_umask()  # mkstemp makes 0600 files; outputs get the usual mode
        for target, tmp in self._staged.items():
            os.chmod(tmp, mode)
            os.replace(tmp, target)
        self._staged.clear()

    def discard(self) -> None:
        """Remove every staged temporary file."""
        for tmp in self._staged.values():
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        self._staged.clear()

    def __enter__(self) -> OutputStage:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
