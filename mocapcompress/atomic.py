"""All-or-nothing output: stage files next to their targets, then commit them together."""

from __future__ import annotations

import errno
import os
import shutil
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
            stage.remove(stale_side_file)      # deleted only if the whole write succeeds
        # target now holds data; on an exception nothing was created, replaced or removed

    The temporary file lives in the target's folder, so each final
    :func:`os.replace` is an atomic rename on the same file system. Committing
    several files cannot be one atomic step, so :meth:`commit` checks every
    target first, keeps a hard link to each file it replaces, and puts the old
    files back if a later step fails: the folder ends up either all new or all
    as it was.
    """

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}
        self._removals: list[Path] = []

    def __call__(self, final: str | os.PathLike[str]) -> Path:
        target = Path(final).absolute()
        if target in self._staged:
            return self._staged[target]
        if target.is_dir():
            raise IsADirectoryError(errno.EISDIR, "a folder is in the way of the output", str(target))
        # Keep the real suffix last: some libraries (pxr) pick the format by extension.
        fd, tmp = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".part{target.suffix}", dir=target.parent)
        os.close(fd)
        self._staged[target] = Path(tmp)
        return Path(tmp)

    def remove(self, final: str | os.PathLike[str]) -> None:
        """Delete ``final`` at commit time (a stale side file the new output no longer has)."""
        target = Path(final).absolute()
        if target not in self._removals and target not in self._staged:
            self._removals.append(target)

    @property
    def targets(self) -> list[Path]:
        """The final paths staged so far."""
        return list(self._staged)

    def commit(self, last: str | os.PathLike[str] | None = None) -> None:
        """Move every staged file into place and apply the removals, or change nothing.

        Parameters
        ----------
        last : path, optional
            The target to move last (the main file, so side files it refers to
            are already in place when it appears).
        """
        order = sorted(self._staged, key=lambda t: last is not None and t == Path(last).absolute())
        removals = [t for t in self._removals if t.exists()]
        for target in [*order, *removals]:
            if target.is_dir():
                raise IsADirectoryError(errno.EISDIR, "a folder is in the way of the output", str(target))
        mode = 0o666 & ~_umask()  # mkstemp makes 0600 files; outputs get the usual mode
        backups: dict[Path, Path | None] = {}  # target -> its old file (None: there was none)
        try:
            for target in [*order, *removals]:
                backups[target] = _keep_old(target)
                if target in self._staged:
                    os.chmod(self._staged[target], mode)
                    os.replace(self._staged[target], target)
                else:
                    os.unlink(target)
        except BaseException:
            for target, old in backups.items():
                if old is None:
                    if target in self._staged and target.exists():
                        os.unlink(target)
                elif target.exists() and os.path.samefile(old, target):
                    os.unlink(old)  # never replaced; rename() between two links of one file is a no-op
                else:
                    os.replace(old, target)
            self.discard()
            raise
        for old in backups.values():
            if old is not None:
                os.unlink(old)
        self._staged.clear()
        self._removals.clear()

    def discard(self) -> None:
        """Remove every staged temporary file and forget the removals."""
        for tmp in self._staged.values():
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        self._staged.clear()
        self._removals.clear()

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


def _keep_old(target: Path) -> Path | None:
    """A second name for ``target``'s current file, so it can be put back; None if there is none."""
    if not target.exists():
        return None
    fd, keep = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=f".old{target.suffix}", dir=target.parent)
    os.close(fd)
    os.unlink(keep)
    try:
        os.link(target, keep)  # no copy: the old inode survives the replace under this name
    except OSError:
        shutil.copy2(target, keep)  # file systems without hard links
    return Path(keep)
